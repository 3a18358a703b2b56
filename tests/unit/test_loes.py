"""Short-period LOES: noise-free recovery of known theta and delay, held delay, structure."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from shortperiod_cases import (
    GAINS_CLOSED,
    TAU_TRUE_S,
    THETA_TRUE,
    clean_record,
    closed_loop_theta,
)

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import IdentifyOptions, frequency_grid, identify, spectra_of
from groundtune.core.loes import THETA_NAMES, a_matrix, fit_short_period
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import SIGNAL_FIELDS, ShortPeriodRecord
from groundtune.errors import DataError, IdentificationError, ScenarioError


@pytest.mark.parametrize("alpha_equation", ["az", "alpha_dot"])
def test_noise_free_open_loop_recovers_theta_and_delay(alpha_equation: str) -> None:
    result = identify(clean_record(), IdentifyOptions(alpha_equation=alpha_equation))
    assert abs(result.delay.tau_s - TAU_TRUE_S) < 1e-3
    rel = np.abs(result.loes.theta - THETA_TRUE) / np.abs(THETA_TRUE)
    assert np.max(rel) < 1e-3, dict(zip(THETA_NAMES, rel, strict=True))
    np.testing.assert_allclose(result.metrics.values, zeta_omega_n(THETA_TRUE), rtol=1e-3)


def test_noise_free_closed_loop_with_held_delay_recovers_closed_loop_matrix() -> None:
    truth = closed_loop_theta(*GAINS_CLOSED)
    result = identify(clean_record(closed=True), IdentifyOptions(tau_s=TAU_TRUE_S))
    assert result.delay.tau_s == TAU_TRUE_S and not result.delay.estimated
    assert result.loes.tau_s == TAU_TRUE_S
    rel = np.abs(result.loes.theta - truth) / np.abs(truth)
    assert np.max(rel) < 1e-3


def test_closed_loop_delay_estimate_is_biased_by_the_feedback() -> None:
    # documents why the paper holds tau from the open-loop maneuver
    result = identify(clean_record(closed=True))
    assert abs(result.delay.tau_s - TAU_TRUE_S) > 1e-3


def test_fine_grid_also_recovers_theta() -> None:
    result = identify(clean_record(), IdentifyOptions(df_hz=0.02))
    rel = np.abs(result.loes.theta - THETA_TRUE) / np.abs(THETA_TRUE)
    assert np.max(rel) < 1e-3


def _cut(record: ShortPeriodRecord, t_end_s: float) -> ShortPeriodRecord:
    keep = record.t_s <= t_end_s + 1e-9
    fields = {name: getattr(record, name)[keep] for name in ("t_s", *SIGNAL_FIELDS)}
    return ShortPeriodRecord(v0_m_s=record.v0_m_s, **fields)


def test_end_term_matters_when_the_record_ends_mid_response() -> None:
    record = _cut(clean_record(), 8.0)  # stops in the middle of the excitation
    opts = IdentifyOptions(alpha_equation="alpha_dot", tau_s=TAU_TRUE_S)
    spectra, _ = spectra_of(record, frequency_grid(record, opts))
    with_end = fit_short_period(spectra, TAU_TRUE_S, alpha_equation="alpha_dot")
    without = replace(spectra, alpha_ends=(0.0, 0.0), q_ends=(0.0, 0.0))
    no_end = fit_short_period(without, TAU_TRUE_S, alpha_equation="alpha_dot")
    err_with = np.max(np.abs(with_end.theta - THETA_TRUE) / np.abs(THETA_TRUE))
    err_without = np.max(np.abs(no_end.theta - THETA_TRUE) / np.abs(THETA_TRUE))
    assert err_with < 1e-3
    assert err_without > 10.0 * err_with


def test_matrices_poles_and_covariance_are_consistent() -> None:
    result = identify(clean_record())
    loes = result.loes
    np.testing.assert_array_equal(loes.a_matrix, a_matrix(loes.theta))
    assert loes.b_matrix.shape == (2, 1)
    np.testing.assert_allclose(
        np.sort_complex(loes.poles),
        np.sort_complex(np.linalg.eigvals(a_matrix(THETA_TRUE))),
        rtol=1e-3,
    )
    assert loes.poles[0].imag >= 0.0
    assert loes.cov.shape == (6, 6)
    np.testing.assert_allclose(loes.cov, loes.cov.T)
    assert np.all(np.linalg.eigvalsh(loes.cov) > -1e-15)


def test_too_short_record_for_band_is_a_data_error() -> None:
    record = clean_record()
    with pytest.raises(DataError, match="frequencies"):
        identify(record, IdentifyOptions(band_hz=(1.0, 1.2)))


def test_band_above_nyquist_is_a_data_error() -> None:
    with pytest.raises(DataError, match="Nyquist"):
        identify(clean_record(), IdentifyOptions(band_hz=(0.5, 30.0)))


def test_bad_options_are_scenario_errors() -> None:
    with pytest.raises(ScenarioError, match="alpha equation"):
        IdentifyOptions(alpha_equation="beta")
    with pytest.raises(ScenarioError, match="metric set"):
        IdentifyOptions(metric_set="nope")
    with pytest.raises(ScenarioError, match="band"):
        IdentifyOptions(band_hz=(2.0, 1.0))
    with pytest.raises(IdentificationError, match="alpha equation"):
        fit_short_period(
            spectra_of(clean_record(), np.linspace(0.25, 2.0, 8))[0],
            0.0,
            alpha_equation="x",  # type: ignore[arg-type]
        )


def test_identify_is_deterministic() -> None:
    a = identify(clean_record())
    b = identify(clean_record())
    np.testing.assert_array_equal(a.loes.theta, b.loes.theta)
    assert a.delay == b.delay


def test_errors_in_variables_correction_removes_the_omega_n_bias() -> None:
    # paper-like alpha signal-to-noise ratio: alpha rms 0.6 deg against sigma 0.15 deg
    spec = ExcitationSpec("multisine", float(np.deg2rad(1.13)), 10.0, 0.1, 2.0)
    clean = simulate_loes(THETA_TRUE, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02)
    rng = np.random.default_rng(77)
    wn_true = zeta_omega_n(THETA_TRUE)[1]
    plain, corrected = [], []
    for _ in range(80):
        noisy = add_noise(clean, NoiseLevels(), rng)
        corrected.append(identify(noisy, IdentifyOptions()).metrics.values[1])
        plain.append(identify(noisy, IdentifyOptions(eiv_correction=False)).metrics.values[1])
    se_mean = np.std(corrected, ddof=1) / np.sqrt(80)
    assert np.mean(plain) - wn_true < -2.0 * se_mean  # plain LS: omega_n biased low
    assert abs(np.mean(corrected) - wn_true) < 2.0 * se_mean


def test_sensor_noise_covariance_matches_residual_covariance_on_a_pure_loes() -> None:
    # the LOES fits the data exactly but for noise, so both covariances describe the same
    noisy = add_noise(clean_record(), NoiseLevels(), np.random.default_rng(3))
    residual = identify(noisy, IdentifyOptions()).loes.cov
    sensor = identify(noisy, IdentifyOptions(covariance="sensor")).loes.cov
    ratio = np.sqrt(np.diag(sensor) / np.diag(residual))
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio
    noise_free = identify(clean_record(), IdentifyOptions(covariance="sensor")).loes.cov
    assert np.all(np.sqrt(np.diag(noise_free)) < 0.03 * np.sqrt(np.diag(sensor)))  # leakage only


def test_unknown_covariance_is_refused() -> None:
    with pytest.raises(ScenarioError, match="covariance"):
        IdentifyOptions(covariance="bootstrap")
