"""Sign-paired maneuvers (issue 14): the signal u, gap, -u; the two windows cut from the record;
identify pooling them; the scenario key, the session plan and the onboard command's param6."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from groundtune.core.sign_pair import pair_windows_s, split_sign_pair
from groundtune.errors import DataError, ScenarioError
from groundtune.session.scenario import load_scenario, scenario_from_dict
from sitl_bridge.params import ParamServer
from sitl_bridge.server.excitation import make_spec
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

BAND = (0.2, 2.0)
THETA = closed_loop_theta(-0.05, 0.06)
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.mark.parametrize("shape", ["multisine", "sweep", "3211", "doublet"])
def test_paired_signal_is_u_then_a_zero_gap_then_minus_u(shape: str) -> None:
    dt = 0.01
    single = generate(ExcitationSpec(shape, 0.02, 4.0, *BAND), dt)  # type: ignore[arg-type]
    spec = ExcitationSpec(shape, 0.02, 4.0, *BAND, sign_pair_gap_s=1.5)  # type: ignore[arg-type]
    pair = generate(spec, dt)
    n, n_gap = single.u_rad.size, 150
    assert spec.paired and spec.played_s == pytest.approx(9.5)
    assert pair.t_s[-1] == pytest.approx(spec.played_s)
    np.testing.assert_allclose(np.diff(pair.t_s), dt, rtol=1e-9)
    np.testing.assert_array_equal(pair.u_rad[:n], single.u_rad)
    np.testing.assert_array_equal(pair.u_rad[n:n + n_gap - 1], 0.0)
    np.testing.assert_array_equal(pair.u_rad[n + n_gap - 1:], -single.u_rad)
    assert pair.t_s[n + n_gap - 1] == pytest.approx(4.0 + 1.5)  # -u starts at T + gap


def test_unpaired_spec_is_unchanged_and_a_negative_gap_refused() -> None:
    spec = ExcitationSpec("multisine", 0.02, 4.0, *BAND)
    assert not spec.paired and spec.played_s == 4.0
    with pytest.raises(ScenarioError, match="sign_pair_gap_s"):
        ExcitationSpec("multisine", 0.02, 4.0, *BAND, sign_pair_gap_s=-1.0)


def _paired_record(even: float, gap_s: float = 3.0, lead_s: float = 1.5) -> ShortPeriodRecord:
    """LOES response to u, gap, -u with an even-order output part (q^2 through a lag)."""
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND, sign_pair_gap_s=gap_s)
    rec = simulate_loes(THETA, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02, lead_s=lead_s,
                        tail_s=1.5)
    q = rec.q_rad_s - rec.q_rad_s[0]
    b, a = signal.bilinear([1.0], [0.3, 1.0], fs=50.0)
    quad = signal.lfilter(b, a, q * q)
    quad *= even * np.std(q) / np.std(quad)
    return replace(rec, q_rad_s=rec.q_rad_s + quad, az_g=rec.az_g - 3.0 * quad)


def test_split_windows_hold_each_half_with_equal_quiet_margins() -> None:
    rec = _paired_record(0.0)
    assert pair_windows_s((1.5, 10.0, 3.0), rec.duration_s) == pytest.approx((0.0, 13.0, 13.0))
    first, second = split_sign_pair(rec, (1.5, 10.0, 3.0))
    assert first.t_s.size == second.t_s.size == 651
    assert first.t_s[0] == pytest.approx(rec.t_s[0])
    assert second.t_s[0] - rec.t_s[0] == pytest.approx(13.0)
    np.testing.assert_allclose(second.eta_rad, -first.eta_rad, atol=1e-12)  # the halves align
    # each window's stick is quiet in its margins (1.5 s) and excites inside
    for w in (first, second):
        t = w.t_s - w.t_s[0]
        assert np.all(w.eta_rad[(t < 1.5 - 1e-9) | (t > 11.5 + 1e-9)] == 0.0)


def test_split_margin_follows_the_shortest_quiet_part_and_a_short_record_is_refused() -> None:
    assert pair_windows_s((1.0, 10.0, 1.0), 25.0) == pytest.approx((0.5, 11.5, 11.0))
    with pytest.raises(DataError, match="second half"):
        pair_windows_s((1.5, 10.0, 3.0), 20.0)


def test_identify_pools_the_pair_and_cancels_the_even_order_part() -> None:
    rec = _paired_record(0.1)
    opts = IdentifyOptions(band_hz=BAND, method="frequency_response", sign_pair_s=(1.5, 10.0, 3.0),
                           phugoid=False)  # a 2-state LOES: no phugoid
    paired = identify(rec, opts)
    first_half = identify(split_sign_pair(rec, (1.5, 10.0, 3.0))[0],
                          replace(opts, sign_pair_s=None))
    truth = zeta_omega_n(THETA)
    assert np.max(np.abs(np.asarray(paired.metrics.values) / truth - 1.0)) < 5e-4
    assert np.max(np.abs(np.asarray(first_half.metrics.values) / truth - 1.0)) > 0.02


def test_equation_error_ignores_the_pair_and_fits_the_whole_record() -> None:
    rec = _paired_record(0.0)
    whole = identify(rec, IdentifyOptions(band_hz=BAND))
    marked = identify(rec, IdentifyOptions(band_hz=BAND, sign_pair_s=(1.5, 10.0, 3.0)))
    np.testing.assert_array_equal(whole.loes.theta, marked.loes.theta)
    assert whole.duration_s == pytest.approx(rec.duration_s)


def test_bad_sign_pair_option_is_refused() -> None:
    with pytest.raises(ScenarioError, match="sign_pair_s"):
        IdentifyOptions(sign_pair_s=(1.5, 10.0, 0.0))


def test_scenario_key_reaches_the_spec_the_plan_and_the_identifier() -> None:
    sc = load_scenario(SCENARIOS / "paper_fr_pair.toml")
    assert sc.excitation_spec().sign_pair_gap_s == 3.0
    assert sc.excitation_plan().window_s == pytest.approx(1.5 + 10 + 3 + 10 + 1.5)
    opts = sc.identify_options()
    assert opts.sign_pair_s == (1.5, 10.0, 3.0) and opts.method == "frequency_response"
    plain = load_scenario(SCENARIOS / "paper_model_based.toml")
    assert plain.identify_options().sign_pair_s is None
    assert plain.excitation_plan().window_s == pytest.approx(13.0)


def test_scenario_pair_with_a_pilot_flown_maneuver_is_refused() -> None:
    raw = {"scenario": {"name": "x"},
           "gains": {"SAS_KQ": {"start": 0.0, "min": -0.1, "max": 0.2, "max_step": 0.05,
                                "perturbation": 0.1, "feedback_state": "q"}},
           "metrics": {"zeta": {"target": 0.7}},
           "excitation": {"source": "pilot", "sign_pair_gap_s": 3.0}}
    with pytest.raises(ScenarioError, match="sign_pair_gap_s"):
        scenario_from_dict(raw)


def test_onboard_command_param6_is_the_gap_nan_takes_exc_gap_zero_is_off() -> None:
    params = ParamServer()
    assert make_spec([0, 1.0, 10.0, 0.2, 2.0, 3.0], params).sign_pair_gap_s == 3.0
    assert make_spec([0, 1.0, 10.0, 0.2, 2.0], params).sign_pair_gap_s == 0.0  # EXC_GAP = 0
    params.set("EXC_GAP", 2.5)
    assert make_spec([0, 1.0, 10.0, 0.2, 2.0, math.nan], params).sign_pair_gap_s == 2.5
    assert make_spec([0, 1.0, 10.0, 0.2, 2.0, 0.0], params).sign_pair_gap_s == 0.0
    with pytest.raises(ValueError, match="EXC_GAP"):
        make_spec([0, 1.0, 10.0, 0.2, 2.0, 31.0], params)
