"""Where the safety gate's actuator lag comes from (issue 15, item 6): the vehicle profile states
the elevator's first-order lag (the SITL profile: the simulator's own value), a scenario may
override it in [safety], and the scenario's limits carry it into the margin check."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from groundtune.core.placement import LinearModel
from groundtune.core.safety import check_update
from groundtune.errors import ScenarioError
from groundtune.link.profiles import available_profiles, load_profile
from groundtune.link.signal_map import profile_from_dict
from groundtune.session.scenario import load_scenario, scenario_from_dict
from sitl_bridge.config import SimConfig
from sitl_bridge.fcs.actuator import ActuatorSpec

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_the_sitl_profile_states_the_simulators_actuator_lag() -> None:
    lag = load_profile("sitl").actuator_tau_s
    assert lag == pytest.approx(SimConfig().actuator_tau_s) == pytest.approx(ActuatorSpec().tau_s)
    assert lag == pytest.approx(0.020)


def test_profiles_without_the_key_state_no_lag_and_bad_values_are_refused() -> None:
    for name in available_profiles():
        assert load_profile(name).actuator_tau_s >= 0.0
    bare = {"name": "x", "signals": {}}
    assert profile_from_dict(bare).actuator_tau_s == 0.0
    for bad in (-0.01, "20 ms", True, 5.0):
        with pytest.raises(ScenarioError, match="actuator_tau_s"):
            profile_from_dict(bare | {"actuator_tau_s": bad})


def _raw(name: str) -> dict[str, object]:
    return copy.deepcopy(tomllib.loads((SCENARIOS / f"{name}.toml").read_text()))


@pytest.mark.parametrize("name", ["turbulence", "turbulence_light", "paper_fr_pair"])
def test_scenarios_on_the_sitl_take_the_profiles_lag(name: str) -> None:
    limits = load_scenario(SCENARIOS / f"{name}.toml").safety_limits()
    assert limits.actuator_tau_s == pytest.approx(0.020)
    assert limits.min_gain_margin_db == 6.0 and limits.min_phase_margin_deg == 45.0


def test_the_scenario_overrides_the_profile_and_the_gate_uses_it() -> None:
    raw = _raw("turbulence")
    raw["safety"]["actuator_tau_s"] = 0.040  # type: ignore[index]
    scenario = scenario_from_dict(raw)
    slow = scenario.safety_limits()
    assert slow.actuator_tau_s == pytest.approx(0.040)
    # the paper's open-loop LOES, a strong k_q (bounds widened for it), no delay left beyond
    # the lag: 39 deg of phase margin with the 40-ms servo, refused naming it; with the SITL
    # profile's 20 ms, 50 deg, accepted
    model = LinearModel(np.array([[-8.058, 1.185], [-18.262, -3.631]]),
                        np.array([0.914, -67.090]))
    feedback = scenario.tuner_config().feedback
    for lag_s, ok in ((0.040, False), (0.020, True)):
        limits = replace(slow, lower=(-2.0, -2.0), upper=(2.0, 2.0), actuator_tau_s=lag_s)
        v = check_update(limits, (0.0, 0.0), (0.0, -1.0), step_limited=False, model=model,
                         model_gains=(0.0, 0.0), feedback=feedback, delay_s=0.0)
        assert v.ok is ok, v.reasons
        assert ok or "phase margin 39." in v.reasons[0] and "40 ms actuator lag" in v.reasons[0]
