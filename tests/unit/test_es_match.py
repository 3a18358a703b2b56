"""Frequency-response LOES identification: exact recovery, no vane, raw sample times, coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundtune.core.es_match import MatchOptions, loes_responses, match_loes
from groundtune.core.excitation import ExcitationSpec, generate, multisine_frequencies
from groundtune.core.freqresp import Samples, frequency_responses
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from groundtune.core.tuner import observation_from_identification
from groundtune.errors import IdentificationError, ScenarioError
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

THETA = closed_loop_theta(-0.05, 0.06)
BAND = (0.2, 2.0)
LOES = MatchOptions(phugoid=False)  # the simulated 2-state LOES has no phugoid (es_transient)


def _record(shape: str = "multisine", tail_s: float = 0.5, dt_s: float = 0.02,
            amp_deg: float = 1.0) -> ShortPeriodRecord:
    spec = ExcitationSpec(shape, math.radians(amp_deg), 10.0, *BAND)  # type: ignore[arg-type]
    return simulate_loes(THETA, TAU_TRUE_S, generate(spec, 0.001), dt_s=dt_s, lead_s=1.0,
                         tail_s=tail_s, gains=(-0.05, 0.06))


def _responses(rec: ShortPeriodRecord, channels: tuple[str, ...] = ("q", "az"),
               excited: tuple[float, ...] | None = None):  # type: ignore[no-untyped-def]
    series = {"q": rec.q_rad_s, "az": rec.az_g, "alpha": rec.alpha_rad}
    t = rec.t_s
    return frequency_responses(Samples(t, rec.eta_rad),
                               {c: Samples(t, series[c]) for c in channels}, BAND,
                               rec.v0_m_s, excited)


def _gamma_error(theta: np.ndarray) -> np.ndarray:
    return np.asarray(zeta_omega_n(theta) / zeta_omega_n(THETA) - 1.0)


@pytest.mark.parametrize("shape", ["multisine", "sweep"])
@pytest.mark.parametrize("channels", [("q", "az"), ("q", "alpha"), ("q", "az", "alpha")])
def test_noise_free_recovers_loes_and_delay(shape: str, channels: tuple[str, ...]) -> None:
    """A short tail (transient at the end) and no vane: theta, tau, zeta, omega_n exact."""
    match = match_loes(_responses(_record(shape), channels), LOES)
    assert abs(match.tau_s - TAU_TRUE_S) < 2e-4
    assert np.max(np.abs(_gamma_error(match.theta))) < 5e-4
    np.testing.assert_allclose(match.theta, THETA, rtol=2e-3, atol=2e-3)
    assert match.cost < 1e-3


def test_multisine_harmonics_grid_recovers_too() -> None:
    rec = _record()
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND)
    match = match_loes(_responses(rec, excited=tuple(multisine_frequencies(spec))), LOES)
    assert np.max(np.abs(_gamma_error(match.theta))) < 5e-4


def test_naive_ratio_is_biased_by_the_end_transient() -> None:
    """Without the end-state term the same record gives a wrong LOES (the term matters)."""
    fr = _responses(_record(tail_s=0.3))
    naive = match_loes(fr, MatchOptions(transient=False))
    corrected = match_loes(fr, LOES)
    assert np.max(np.abs(_gamma_error(naive.theta))) > 10 * np.max(
        np.abs(_gamma_error(corrected.theta)))


def test_gaps_and_uneven_samples() -> None:
    """Samples at jittered times with 10 % dropped, independently per signal: no resampling."""
    rec = _record(dt_s=0.004)
    rng = np.random.default_rng(7)

    def thin(x: np.ndarray) -> Samples:
        keep = np.sort(rng.choice(rec.t_s.size, size=rec.t_s.size // 5, replace=False))
        keep = keep[rng.random(keep.size) > 0.1]
        keep = np.unique(np.concatenate([[0], keep, [rec.t_s.size - 1]]))
        return Samples(rec.t_s[keep], x[keep])

    fr = frequency_responses(thin(rec.eta_rad), {"q": thin(rec.q_rad_s), "az": thin(rec.az_g)},
                             BAND, rec.v0_m_s)
    match = match_loes(fr, LOES)
    assert np.max(np.abs(_gamma_error(match.theta))) < 0.01
    assert abs(match.tau_s - TAU_TRUE_S) < 2e-3


def test_responses_are_the_loes_transfer_functions() -> None:
    """q/eta and a_z/eta of the model agree with the output equation alpha_dot - q = g/V a_z."""
    s = 1j * 2 * np.pi * np.array([0.3, 1.0, 1.7])
    g = loes_responses(THETA, 0.0, s, 24.0, ("alpha", "q", "az"))
    np.testing.assert_allclose(g[:, 2], (24.0 / 9.80665) * (s * g[:, 0] - g[:, 1]))


def test_monte_carlo_coverage_of_zeta_and_omega_n() -> None:
    """At the SITL's sensor noise, the +-2 sigma bands cover the truth ~95 % (>= 0.88 of 120),
    and the predicted sigma matches the scatter (z-score sd within 0.8-1.25)."""
    clean = _record(tail_s=1.0)
    truth = zeta_omega_n(THETA)
    rng = np.random.default_rng(2024)
    inside, z_scores = np.zeros(2), []
    runs = 120
    for _ in range(runs):
        idn = identify(add_noise(clean, NoiseLevels(), rng),
                       IdentifyOptions(band_hz=BAND, method="frequency_response",
                                       covariance="sensor", phugoid=False))
        sd = np.sqrt(np.diag(idn.metrics.cov))
        z = (idn.metrics.values - truth) / sd
        z_scores.append(z)
        inside += np.abs(z) <= 2.0
    coverage = inside / runs
    assert np.all(coverage >= 0.88), coverage
    assert np.all(np.abs(np.std(z_scores, axis=0) - 1.0) < 0.25), np.std(z_scores, axis=0)
    assert np.all(coverage <= 1.0)
    assert np.all(np.abs(np.mean(z_scores, axis=0)) < 0.35)  # no bias beyond a third of sigma


def test_identify_dispatch_returns_the_same_result_type() -> None:
    rec = _record()
    idn = identify(rec, IdentifyOptions(band_hz=BAND, method="frequency_response",
                                       phugoid=False))
    assert idn.method == "frequency_response"
    assert idn.match_cost is not None and idn.match_cost < 1e-3
    assert idn.stick_delay is not None  # closed loop: not the LOES delay, reported beside it
    assert abs(idn.delay.tau_s - TAU_TRUE_S) < 2e-4
    obs = observation_from_identification(idn)
    assert obs.theta is not None and obs.theta_cov is not None and obs.model is not None
    assert np.all(np.linalg.eigvalsh(obs.theta_cov) >= -1e-12)
    d = idn.to_dict()
    assert d["delay_kind"] == "loes_equivalent" and d["method"] == "frequency_response"
    ee = identify(rec, IdentifyOptions(band_hz=BAND))
    assert ee.method == "equation_error" and ee.to_dict()["delay_kind"] == "stick_to_elevator"


def test_bad_settings_are_named() -> None:
    with pytest.raises(ScenarioError, match="frequency_response"):
        IdentifyOptions(method="output_error")
    with pytest.raises(ScenarioError, match="need q"):
        IdentifyOptions(channels=("az", "alpha"))
    with pytest.raises(IdentificationError, match="transient terms"):
        MatchOptions(terms=("bogus",))


def test_delay_on_the_window_edge_is_refused() -> None:
    """A window that excludes the true delay (0.049 s): the match refuses, naming J."""
    fr = _responses(_record())
    with pytest.raises(IdentificationError, match="no interior minimum"):
        match_loes(fr, MatchOptions(max_delay_s=0.02))
