"""The [identification] method key, and vane-free identification on the SITL."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import identify
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import ScenarioError
from groundtune.session.scenario import load_scenario, scenario_from_dict
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation, fly_maneuver

ROOT = Path(__file__).resolve().parents[2]


def _raw(**identification: object) -> dict[str, object]:
    base = load_scenario(ROOT / "scenarios" / "paper_baseline.toml").raw
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    raw["identification"] = {**raw["identification"], **identification}  # type: ignore[dict-item]
    return raw


def test_method_key_defaults_and_choices() -> None:
    assert scenario_from_dict(_raw()).identify_options().method == "equation_error"
    fr = scenario_from_dict(_raw(method="frequency_response", channels="q, az, alpha"))
    assert fr.identify_options().method == "frequency_response"
    assert fr.identify_options().channels == ("q", "az", "alpha")
    with pytest.raises(ScenarioError, match="frequency_response"):
        scenario_from_dict(_raw(method="output_error"))
    with pytest.raises(ScenarioError, match="need q"):
        scenario_from_dict(_raw(method="frequency_response", channels="az"))


def test_paper_no_alpha_scenario_identifies_from_q_and_az() -> None:
    sc = load_scenario(ROOT / "scenarios" / "paper_no_alpha.toml")
    opts = sc.identify_options()
    assert opts.method == "frequency_response" and "alpha" not in opts.channels


@pytest.fixture(scope="module")
def sitl_record() -> ShortPeriodRecord:
    cfg = replace(SimConfig(), noise_scale=0.0)
    spec = ExcitationSpec("multisine", math.radians(0.1), 10.0, 0.2, 2.0)
    return fly_maneuver(Simulation(cfg, seed=0), spec, lead_s=1.5, tail_s=1.5)


def test_vane_free_identification_on_the_sitl(sitl_record: ShortPeriodRecord) -> None:
    """The alpha channel replaced by garbage changes nothing: q and a_z alone identify.
    (The scenario's maneuvers are sign pairs; this record is one half, identified alone.)"""
    opts = replace(load_scenario(ROOT / "scenarios" / "paper_no_alpha.toml").identify_options(),
                   sign_pair_s=None)
    with_vane = identify(sitl_record, opts)
    garbage = replace(sitl_record, alpha_rad=np.random.default_rng(0).normal(
        size=sitl_record.t_s.size))
    without = identify(garbage, opts)
    np.testing.assert_array_equal(with_vane.metrics.values, without.metrics.values)
    from sitl_bridge.truth import truth as truth_oracle

    zeta, wn = with_vane.metrics.values
    truth = truth_oracle(0.0, 0.0, band_hz=(0.2, 2.0))  # the bare airframe's q/a_z match
    assert zeta == pytest.approx(truth.zeta, rel=0.01)
    assert wn == pytest.approx(truth.omega_n, rel=0.01)
    assert with_vane.stick_delay is not None
    assert with_vane.stick_delay.tau_s == pytest.approx(0.0499, abs=0.002)
