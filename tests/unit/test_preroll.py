"""The periodic pre-roll (issue 14): ``ExcitationSpec.preroll_s`` plays the multisine period's
last ``preroll_s`` before the period, and ``IdentifyOptions.period_s`` identifies the frequency
response on exactly that period (its lines are DFT bins of it), referenced to the quiet lead's
trim and starting in the pre-roll's end state; the scenario key ``[excitation] preroll_s``,
the plan (one-signal maneuvers only) and the onboard command's param7."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import signal

from groundtune.core.excitation import ExcitationSpec, generate, multisine_frequencies
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.period import split_period
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError, ScenarioError
from groundtune.protocol.session_commands import ExcitationPlan
from groundtune.session.scenario import load_scenario, scenario_from_dict
from sitl_bridge.params import ParamServer
from sitl_bridge.server.excitation import make_spec
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
BAND = (0.2, 2.0)
THETA = closed_loop_theta(-0.05, 0.06)
LEAD_S, PRE_S, T_S = 1.0, 1.5, 10.0


def _spec(preroll_s: float = PRE_S, harmonics: str = "all") -> ExcitationSpec:
    return ExcitationSpec("multisine", math.radians(1.0), T_S, *BAND, preroll_s=preroll_s,
                          harmonics=harmonics)  # type: ignore[arg-type]


def test_pre_rolled_signal_is_the_period_s_last_part_then_the_period() -> None:
    dt = 0.01
    period = generate(_spec(0.0), dt).u_rad
    pre = generate(_spec(), dt)
    m = int(round(PRE_S / dt))
    assert pre.spec.played_s == pytest.approx(PRE_S + T_S)
    assert pre.t_s[-1] == pytest.approx(PRE_S + T_S)
    np.testing.assert_array_equal(pre.u_rad[m:], period)
    np.testing.assert_array_equal(pre.u_rad[:m], period[-1 - m:-1])
    assert abs(pre.u_rad[0]) > 0.0  # the stick steps onto the periodic signal
    assert pre.u_rad[-1] == 0.0


@pytest.mark.parametrize("kwargs", [
    {"shape": "sweep"}, {"sign_pair_gap_s": 3.0}, {"preroll_s": 10.5}, {"preroll_s": -1.0},
    {"preroll_s": math.nan}])
def test_pre_roll_needs_a_multisine_flown_once_and_at_most_one_period(
        kwargs: dict[str, Any]) -> None:
    base: dict[str, Any] = {"shape": "multisine", "amplitude_rad": 0.01, "duration_s": T_S,
                            "preroll_s": 1.0}
    with pytest.raises(ScenarioError, match="pre-roll|preroll_s"):
        ExcitationSpec(**{**base, **kwargs})


def _record(spec: ExcitationSpec, sign: float = 1.0, even: float = 0.0) -> ShortPeriodRecord:
    """The LOES flown from rest (quiet lead, the pre-rolled multisine, a tail), with
    ``even`` x rms(q) of a quadratic output part (q^2 through a 0.3-s lag)."""
    sig = generate(spec, 0.001)
    sig = replace(sig, u_rad=sign * sig.u_rad)
    rec = simulate_loes(THETA, TAU_TRUE_S, sig, dt_s=0.02, lead_s=LEAD_S, tail_s=0.5)
    if even == 0.0:
        return rec
    q = rec.q_rad_s - rec.q_rad_s[0]
    b, a = signal.bilinear([1.0], [0.3, 1.0], fs=50.0)
    quad = signal.lfilter(b, a, q * q)
    quad *= even * np.std(q) / np.std(quad)
    return replace(rec, q_rad_s=rec.q_rad_s + quad, az_g=rec.az_g - 3.0 * quad)


def _options(spec: ExcitationSpec) -> IdentifyOptions:
    return IdentifyOptions(band_hz=BAND, method="frequency_response", phugoid=False,
                           period_s=(LEAD_S + spec.preroll_s, T_S),
                           excited_hz=tuple(float(f) for f in multisine_frequencies(spec)))


def _error(theta: np.ndarray) -> float:
    return float(np.max(np.abs(zeta_omega_n(theta) / zeta_omega_n(THETA) - 1.0)))


def test_split_period_shares_the_start_sample_and_refuses_a_short_record() -> None:
    rec = _record(_spec())
    before, period = split_period(rec, (LEAD_S + PRE_S, T_S))
    assert before.t_s[-1] == period.t_s[0]
    assert before.t_s[-1] - rec.t_s[0] == pytest.approx(LEAD_S + PRE_S)
    assert period.duration_s == pytest.approx(T_S)
    with pytest.raises(DataError, match="ends before the period"):
        split_period(rec, (LEAD_S + PRE_S + 1.0, T_S))
    with pytest.raises(ScenarioError, match="exclude each other"):
        IdentifyOptions(method="frequency_response", period_s=(2.5, T_S),
                        sign_pair_s=(1.0, T_S, 3.0))


def test_the_period_of_a_linear_loes_gives_its_metrics_on_the_multisine_lines() -> None:
    spec = _spec()
    idn = identify(_record(spec), _options(spec))
    np.testing.assert_allclose(idn.freq_hz, multisine_frequencies(spec))
    assert _error(idn.loes.theta) < 5e-4, _error(idn.loes.theta)  # measured 2.7e-5
    assert abs(idn.delay.tau_s - TAU_TRUE_S) < 2e-3


def test_a_period_without_its_lines_is_refused() -> None:
    spec = _spec()
    with pytest.raises(DataError, match="excited_hz"):
        identify(_record(spec), replace(_options(spec), excited_hz=None))


def test_odd_pre_rolled_period_removes_the_even_order_bias_of_one_record() -> None:
    """Near periodic steady state the quadratic part of an odd multisine's response lies on
    the unexcited even lines: one pre-rolled record is then nearly unbiased; with every
    harmonic excited it is not, nor is the odd multisine flown without the pre-roll."""
    odd, every = _spec(harmonics="odd"), _spec(harmonics="all")
    err_odd = _error(identify(_record(odd, even=0.1), _options(odd)).loes.theta)
    err_all = _error(identify(_record(every, even=0.1), _options(every)).loes.theta)
    burst = _spec(0.0, harmonics="odd")
    burst_opts = IdentifyOptions(band_hz=BAND, method="frequency_response", phugoid=False,
                                 excited_hz=tuple(float(f) for f in multisine_frequencies(burst)))
    err_burst = _error(identify(_record(burst, even=0.1), burst_opts).loes.theta)
    # measured: odd pre-rolled 1.1e-4, all harmonics pre-rolled 1.9e-2, odd burst 5.2e-3
    assert min(err_all, err_burst) > 3e-3, (err_all, err_burst)
    assert err_odd < 1e-3, err_odd


# --- the scenario key, the plan and the onboard command ---------------------------------------

def _raw(**excitation: Any) -> dict[str, Any]:
    return {"scenario": {"name": "x"},
            "gains": {"SAS_KQ": {"start": 0.0, "min": -0.1, "max": 0.2, "max_step": 0.05,
                                 "perturbation": 0.1, "feedback_state": "q"}},
            "metrics": {"zeta": {"target": 0.7}},
            "identification": {"method": "frequency_response", "band_hz": [0.2, 2.0]},
            "excitation": {"f_min_hz": 0.2, **excitation}}


def test_the_shipped_quick_start_pre_rolls_maneuver_1_inside_its_13_s() -> None:
    sc = load_scenario(SCENARIOS / "paper_fr_pair.toml")
    plan = sc.excitation_plan()
    first = plan.for_maneuver(0)
    assert plan.preroll_s == 1.0 and first.spec_preroll_s == 1.0
    assert first.window_s == pytest.approx(13.0)
    assert sc.identify_options(flown=first).period_s == pytest.approx((1.5, 10.0))
    second = plan.for_maneuver(1)  # the sign pairs: no pre-roll, no period cut
    opts = sc.identify_options(flown=second)
    assert (second.period_s, opts.period_s, opts.excited_hz) == (None, None, None)


def test_default_is_no_pre_roll() -> None:
    sc = scenario_from_dict(_raw(sign_pair_gap_s=3.0, sign_pair_from=2, duration_s=10.0))
    plan = sc.excitation_plan()
    assert plan.preroll_s == 0.0 and sc.excitation_spec().preroll_s == 0.0
    for index in (0, 1):
        flown = plan.for_maneuver(index)
        opts = sc.identify_options(flown=flown)
        assert (flown.period_s, opts.period_s, opts.excited_hz) == (None, None, None)
    assert plan.for_maneuver(0).window_s == pytest.approx(13.0)


def test_the_key_pre_rolls_the_one_signal_maneuvers_only() -> None:
    sc = scenario_from_dict(_raw(preroll_s=1.5, sign_pair_gap_s=3.0, sign_pair_from=2,
                                 duration_s=10.0))
    plan = sc.excitation_plan()
    first, second = plan.for_maneuver(0), plan.for_maneuver(1)
    assert first.period_s == (1.5 + 1.5, 10.0)
    assert first.window_s == pytest.approx(1.5 + 1.5 + 10.0 + 1.5)
    opts = sc.identify_options(flown=first)
    assert opts.period_s == first.period_s
    np.testing.assert_allclose(opts.excited_hz, np.arange(2, 21) / 10.0)
    assert (second.spec_preroll_s, second.period_s) == (0.0, None)
    assert sc.identify_options(flown=second).period_s is None
    assert second.window_s == pytest.approx(1.5 + 23.0 + 1.5)


@pytest.mark.parametrize("bad", [{"shape": "sweep"}, {"source": "pilot"}, {"lead_s": 0.1},
                                 {"duration_s": 5.0, "preroll_s": 6.0}])
def test_loader_refuses_a_pre_roll_it_cannot_fly_or_cut(bad: dict[str, Any]) -> None:
    with pytest.raises(ScenarioError, match="preroll_s"):
        scenario_from_dict(_raw(**{"preroll_s": 1.5, **bad}))


def test_plan_refuses_a_bad_pre_roll() -> None:
    with pytest.raises(ScenarioError, match="preroll_s"):
        ExcitationPlan("multisine", 0.01, 10.0, 0.2, 2.0, preroll_s=-1.0)


def test_onboard_command_param7_is_the_pre_roll_nan_takes_exc_pre_zero_is_none() -> None:
    params = ParamServer()
    base = [0, 1.0, 10.0, 0.2, 2.0, 0.0]
    assert make_spec(base + [1.5], params).preroll_s == 1.5
    assert make_spec(base + [0.0], params).preroll_s == 0.0
    assert make_spec(base, params).preroll_s == 0.0  # EXC_PRE = 0
    params.set("EXC_PRE", 1.2)
    assert make_spec(base + [math.nan], params).preroll_s == pytest.approx(1.2)
    assert make_spec(base + [0.0], params).preroll_s == 0.0
    with pytest.raises(ValueError, match="EXC_PRE"):
        make_spec(base + [200.0], params)
