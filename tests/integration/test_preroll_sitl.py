"""The pre-rolled multisine ([excitation] preroll_s, issue 14) on the noise-free SITL, flown
and identified as a session flies maneuver 1 (one 1° record): at the open loop, the quick
start's maneuver 1, within 1 % of the truth (measured zeta -0.5 %, omega_n -0.6 %; the same
record without the pre-roll: -2.0 %, -0.8 %); at the paper's final gains not (measured -4.5 %,
-2.1 %; without: -7.0 %, -3.9 %): near periodic steady state the airframe's even-order
response of a multisine exciting every harmonic lies on its excited lines (the sign pair
cancels it)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from bench.invariance import BAND, GAIN_POINTS
from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import identify
from groundtune.protocol.session_commands import ExcitationPlan
from groundtune.session.scenario import load_scenario
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation, fly_maneuver
from sitl_bridge.truth import truth
from tests.unit.test_preroll import SCENARIOS

pytestmark = pytest.mark.integration


def _errors_pct(point: str, preroll_s: float, preroll_lead_s: float | None = None
                ) -> tuple[float, float]:
    sc = load_scenario(SCENARIOS / "paper_fr_pair.toml")
    plan: ExcitationPlan = replace(sc.excitation_plan(), preroll_s=preroll_s,
                                   preroll_lead_s=preroll_lead_s).for_maneuver(0)
    gains = GAIN_POINTS[point]
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec("multisine", plan.amplitude_rad, plan.duration_s, plan.f_min_hz,
                          plan.f_max_hz, preroll_s=plan.spec_preroll_s)
    rec = fly_maneuver(Simulation(cfg), spec, lead_s=plan.lead_s, tail_s=plan.tail_s)
    zeta, wn = identify(rec, sc.identify_options(flown=plan)).metrics.values
    ref = truth(gains[0], gains[1], band_hz=BAND)
    return 100.0 * (zeta / ref.zeta - 1.0), 100.0 * (wn / ref.omega_n - 1.0)


def test_open_loop_pre_rolled_record_within_one_percent_and_closer_than_without() -> None:
    pre, plain = _errors_pct("open", 1.5), _errors_pct("open", 0.0)
    assert max(abs(e) for e in pre) < 1.0, pre
    assert abs(pre[0]) < abs(plain[0]) - 0.5, (pre, plain)
    assert math.isfinite(plain[1])


@pytest.mark.xfail(strict=True, reason="issue 14: near steady state the even-order response "
                   "of an every-harmonic multisine lies on its excited lines (measured zeta "
                   "-4.5 %, omega_n -2.1 % at these gains)")
def test_paper_gains_pre_rolled_record_within_one_percent() -> None:
    assert max(abs(e) for e in _errors_pct("paper", 1.5)) < 1.0


def test_a_pre_roll_in_the_lead_reads_the_open_loop_when_it_starts_the_slow_states_right(
        ) -> None:
    """Maneuver 1 kept at 13 s (quiet lead 0.5 s, then the pre-roll: ``preroll_lead_s``):
    what decides its zeta is the pre-roll's stick integral, not its length
    (bench/preroll_length.py). 1.0 s integrates to -0.141 deg s, the slow states' periodic
    steady-state value of this multisine being -0.143: measured zeta -0.10 %, omega_n -0.85 %;
    1.2 s integrates to +0.004 deg s, as no pre-roll (0): zeta -1.65 % (none: -1.97 %)."""
    right, wrong = _errors_pct("open", 1.0, 0.5), _errors_pct("open", 1.2, 0.5)
    assert abs(right[0]) < 0.5 and abs(right[1]) < 1.0, right
    assert wrong[0] < right[0] - 1.0, (right, wrong)
