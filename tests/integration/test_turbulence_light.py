"""The MIL-F-8785C light-turbulence scenario loads, and the first in-process maneuver in it
identifies (issue 15, item 1; the campaign figures are bench/turbulence.py's)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.simdrive import run_session
from groundtune.session.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ONE_FR_MANEUVER = ("strategy.name=model_based+identification.method=frequency_response"
                   "+strategy.max_maneuvers=1")


def test_light_scenario_sets_the_mil_light_w20_and_twice_the_noise() -> None:
    light = load_scenario(SCENARIOS / "turbulence_light.toml")
    moderate = load_scenario(SCENARIOS / "turbulence.toml")
    cfg = sim_config(light)
    assert cfg.turbulence_w20_m_s == pytest.approx(7.7)
    assert cfg.noise_scale == pytest.approx(2.0)
    assert sim_config(moderate).turbulence_w20_m_s == pytest.approx(3.0)
    assert light.name == "turbulence_light"
    assert light.tuner_config() == moderate.tuner_config()  # otherwise as turbulence.toml


@pytest.mark.integration
def test_one_maneuver_in_light_turbulence_identifies_near_the_truth() -> None:
    light = load_scenario(SCENARIOS / "turbulence_light.toml")
    rec = run_session(light, 3, strategy=ONE_FR_MANEUVER)
    assert rec.maneuvers_used >= 1 and not rec.rejections, rec.rejections
    est = rec.estimates[0]
    assert len(est.truth_metrics) == 2
    for value, truth in zip(est.metrics, est.truth_metrics, strict=True):
        assert math.isfinite(value)
        assert abs(value / truth - 1.0) < 0.25, (est.metrics, est.truth_metrics)
    assert "departed" not in rec.reason
