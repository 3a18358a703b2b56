"""The pre-rolled maneuver's own lead and tail (issue 14): ``[excitation] preroll_lead_s`` and
``preroll_tail_s`` let the periodic pre-roll take the place of part of the quiet lead (and the
tail, which the period's response does not use), so that a pre-rolled maneuver 1 keeps the
13 s of the unrolled one. Off by default: the quick start's plans are as before."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import identify
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.errors import DataError, ScenarioError
from groundtune.protocol.session_commands import ExcitationPlan
from groundtune.session.scenario import load_scenario, scenario_from_dict
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _raw(**excitation: Any) -> dict[str, Any]:
    return {"scenario": {"name": "t"},
            "gains": {"SAS_KQ": {"start": 0.0, "min": -0.1, "max": 0.2, "max_step": 0.05}},
            "metrics": {"zeta": {"target": 0.7}},
            "identification": {"method": "frequency_response", "band_hz": [0.2, 2.0]},
            "excitation": {"f_min_hz": 0.2, "duration_s": 10.0, "lead_s": 1.5,
                           "tail_s": 1.5, **excitation}}


def _quick_start_pre_rolled(**keys: Any) -> dict[str, Any]:
    return _raw(**{"preroll_s": 1.3, "sign_pair_gap_s": 3.0, "sign_pair_from": 2, **keys})


def test_default_plans_are_unchanged() -> None:
    plan = scenario_from_dict(_raw(sign_pair_gap_s=3.0, sign_pair_from=2)).excitation_plan()
    assert (plan.preroll_lead_s, plan.preroll_tail_s) == (None, None)
    first, second = plan.for_maneuver(0), plan.for_maneuver(1)
    assert (first.lead_s, first.tail_s, second.lead_s, second.tail_s) == (1.5, 1.5, 1.5, 1.5)
    assert (first.window_s, second.window_s) == pytest.approx((13.0, 26.0))


def test_the_quick_start_flies_the_pre_roll_in_a_half_second_lead() -> None:
    plan = load_scenario(SCENARIOS / "paper_fr_pair.toml").excitation_plan()
    first, second = plan.for_maneuver(0), plan.for_maneuver(1)
    assert (first.lead_s, first.tail_s, second.lead_s, second.tail_s) == (0.5, 1.5, 1.5, 1.5)
    assert (first.window_s, second.window_s) == pytest.approx((13.0, 26.0))
    assert first.period_s == pytest.approx((1.5, 10.0))


def test_pre_rolled_maneuver_flies_its_own_lead_and_keeps_its_length() -> None:
    sc = scenario_from_dict(_quick_start_pre_rolled(preroll_lead_s=0.2))
    plan = sc.excitation_plan()
    first, second = plan.for_maneuver(0), plan.for_maneuver(1)
    assert (first.lead_s, first.tail_s) == (0.2, 1.5)
    assert first.window_s == pytest.approx(13.0)
    assert first.period_s == pytest.approx((1.5, 10.0))
    assert sc.identify_options(flown=first).period_s == pytest.approx((1.5, 10.0))
    assert (first.preroll_lead_s, first.preroll_tail_s) == (None, None)
    assert first.for_maneuver(0) == first  # resolved: flown as it stands
    # the sign pairs from maneuver 2 keep the scenario's lead and play no pre-roll
    assert (second.lead_s, second.tail_s, second.spec_preroll_s) == (1.5, 1.5, 0.0)
    assert second.window_s == pytest.approx(26.0)


def test_pre_rolled_tail_is_its_own_too() -> None:
    sc = scenario_from_dict(_quick_start_pre_rolled(preroll_s=1.5, preroll_lead_s=0.2,
                                                    preroll_tail_s=1.3))
    first = sc.excitation_plan().for_maneuver(0)
    assert (first.lead_s, first.tail_s) == (0.2, 1.3)
    assert first.window_s == pytest.approx(13.0)
    assert first.period_s == pytest.approx((1.7, 10.0))
    assert sc.excitation_plan().for_maneuver(1).tail_s == 1.5


@pytest.mark.parametrize("bad", [{"preroll_lead_s": 0.1},
                                 {"preroll_s": 0.0, "preroll_lead_s": 0.5},
                                 {"preroll_s": 0.0, "preroll_tail_s": 0.5}])
def test_loader_refuses_a_lead_it_cannot_read_the_trim_in_or_a_key_that_does_nothing(
        bad: dict[str, Any]) -> None:
    with pytest.raises(ScenarioError, match="preroll"):
        scenario_from_dict(_quick_start_pre_rolled(**bad))


def test_a_short_scenario_lead_is_fine_when_the_pre_rolled_lead_is_long_enough() -> None:
    sc = scenario_from_dict(_raw(preroll_s=1.0, lead_s=0.1, preroll_lead_s=0.5))
    assert sc.excitation_plan().for_maneuver(0).lead_s == 0.5


def test_plan_refuses_a_negative_lead() -> None:
    with pytest.raises(ScenarioError, match="preroll_lead_s"):
        ExcitationPlan("multisine", 0.01, 10.0, 0.2, 2.0, preroll_s=1.0, preroll_lead_s=-0.1)


def test_the_record_of_the_short_lead_is_cut_at_its_period() -> None:
    """A linear LOES flown with the plan's own lead and tail: the identification the scenario
    sets up for that plan reads the LOES's metrics; cut on the scenario's lead_s instead
    (the period 1.3 s late) the record does not even hold the period."""
    sc = scenario_from_dict(_quick_start_pre_rolled(preroll_lead_s=0.2, preroll_tail_s=1.0))
    first = sc.excitation_plan().for_maneuver(0)
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, 0.2, 2.0, preroll_s=1.3)
    theta = closed_loop_theta(-0.05, 0.06)
    rec = simulate_loes(theta, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02,
                        lead_s=first.lead_s, tail_s=first.tail_s)
    assert rec.duration_s == pytest.approx(first.window_s, abs=0.03)
    idn = identify(rec, sc.identify_options(flown=first))
    error = np.max(np.abs(zeta_omega_n(idn.loes.theta) / zeta_omega_n(theta) - 1.0))
    assert error < 2e-3, error
    with pytest.raises(DataError, match="ends before the period"):
        identify(rec, sc.identify_options(flown=replace(first, lead_s=1.5)))
