"""The end-state handling and the quadrature of the frequency-response match (issue #14):
the phugoid split of the end state, and the spline quadrature onto the truth's log grid."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundtune.core.es_match import MatchOptions, match_loes
from groundtune.core.es_transient import end_split, phugoid_rad_s
from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.freqresp import Samples, frequency_responses, truth_grid_projection
from groundtune.core.loes import G0_M_S2
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import zeta_omega_n
from sitl_bridge.config import SimConfig
from sitl_bridge.truth import truth
from sitl_bridge.truth.linear_loop import closed_loop_response
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

THETA = closed_loop_theta(-0.05, 0.06)
BAND = (0.2, 2.0)
PAPER_GAINS = (-0.1564, 0.068)


def _responses(lead_tail_s: float, duration_s: float = 10.0):  # type: ignore[no-untyped-def]
    spec = ExcitationSpec("multisine", math.radians(1.0), duration_s, *BAND)
    rec = simulate_loes(THETA, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02,
                        lead_s=lead_tail_s, tail_s=lead_tail_s, gains=(-0.05, 0.06))
    return frequency_responses(Samples(rec.t_s, rec.eta_rad), {
        "q": Samples(rec.t_s, rec.q_rad_s), "az": Samples(rec.t_s, rec.az_g)}, BAND, rec.v0_m_s)


@pytest.mark.parametrize("channels", [("q", "az"), ("q", "alpha"), ("q", "az", "alpha")])
def test_end_split_recovers_the_short_period_and_phugoid_states(
        channels: tuple[str, ...]) -> None:
    """Measured values built from known short-period and phugoid states give them back."""
    fr = _responses(1.0)
    la, lq, le, ma, mq, me = THETA
    alpha_sp, q_sp, q_ph, theta_ph, eta = 0.004, -0.02, 0.011, -0.03, 0.001
    k = fr.v0_m_s / G0_M_S2
    values = {"q": q_sp + q_ph, "alpha": alpha_sp,
              "az": k * (la * alpha_sp + (lq - 1.0) * q_sp + le * eta) - k * q_ph}
    rate = ma * alpha_sp + mq * q_sp + me * eta - phugoid_rad_s(fr.v0_m_s) ** 2 * theta_ph
    fr = replace(fr, channels=channels, end_values=np.array([values[c] for c in channels]),
                 stick_end=eta, q_end_rate=rate, pitch_end=theta_ph)
    split = end_split(THETA, fr)
    assert split is not None
    np.testing.assert_allclose(split[0], [alpha_sp, q_sp], rtol=1e-9, atol=1e-12)
    assert split[1] == pytest.approx(q_ph, rel=1e-9)
    assert split[2] == theta_ph


def test_records_report_the_end_rate_and_pitch_change() -> None:
    fr = _responses(0.5)
    assert fr.q_end_rate is not None and fr.pitch_end is not None
    assert fr.band_hz == BAND
    assert abs(fr.pitch_end) > 0.0  # a 2-state LOES integrates its q into a pitch change
    assert end_split(THETA, replace(fr, q_end_rate=None)) is None


def test_projection_interpolates_smooth_residuals_onto_the_truth_grid() -> None:
    freq = np.arange(2, 26) / 11.0  # an 11-s record's harmonics, one beyond each band edge
    p = truth_grid_projection(freq, BAND)
    h = math.log(BAND[1] / BAND[0]) / 39.0
    target = np.geomspace(*BAND, 40)
    smooth = np.log(freq) ** 3 - np.log(freq)
    np.testing.assert_allclose(p @ smooth / math.sqrt(h), np.log(target) ** 3 - np.log(target),
                               atol=1e-3)
    np.testing.assert_allclose(p.sum(axis=1), math.sqrt(h), rtol=1e-9)  # constants exact


@pytest.mark.parametrize("lead_tail_s", [0.5, 1.0, 1.5])
def test_exact_response_on_the_record_grid_gives_the_truth(lead_tail_s: float) -> None:
    """The linearized SITL loop's own response on the record harmonics (no transient): the
    match gives the truth's zeta, omega_n within 0.2 % whatever the record length (as cells
    over the 11-s record's harmonics: +1.1 % on zeta at the paper gains)."""
    fr = _responses(lead_tail_s)
    cfg = replace(SimConfig(), k_alpha=PAPER_GAINS[0], k_q=PAPER_GAINS[1])
    g = closed_loop_response(cfg, fr.omega, ("q", "az"))
    exact = np.column_stack([g["q"], g["az"]])
    fr = replace(fr, output_f=exact * fr.input_f[:, None], response=exact,
                 v0_m_s=cfg.airspeed_m_s)
    ref = truth(*PAPER_GAINS, band_hz=BAND)
    match = match_loes(fr, MatchOptions(transient=False, quadrature="spline"))
    err = zeta_omega_n(match.theta) / np.array([ref.zeta, ref.omega_n]) - 1.0
    assert np.max(np.abs(err)) < 2e-3, err
    assert match.cost == pytest.approx(ref.match.cost, rel=0.25)  # the truth's cost, too
