"""Trim is a fixed point and meets the calibration; atmosphere; a second airframe trims."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sitl_bridge.aero_data import default_aero
from sitl_bridge.model.atmosphere import isa, isa_density
from sitl_bridge.model.plant import Plant
from sitl_bridge.model.trim import TrimError
from sitl_bridge.model.ultrastick120 import ULTRASTICK_MASS, UltraStick120
from sitl_bridge.sim import default_plant, default_trim

V, H = 24.384, 304.8


def test_isa_known_values() -> None:
    assert isa(0.0).density_kg_m3 == pytest.approx(1.2250, abs=1e-4)
    assert isa_density(304.8) == pytest.approx(1.1896, abs=1e-4)  # notes §5.1
    assert isa(304.8).temperature_k == pytest.approx(286.17, abs=0.01)


def test_trim_is_a_fixed_point() -> None:
    trim = default_trim(V, H)
    d = default_plant().derivatives(trim.state, trim.inputs)
    names = default_plant().state_names
    for name, value in zip(names, d, strict=True):
        expected = V if name == "north" else 0.0
        assert value == pytest.approx(expected, abs=1e-9), name


def test_trim_meets_paper_condition() -> None:
    trim = default_trim(V, H)
    assert 2.0 <= math.degrees(trim.alpha_rad) <= 2.8
    assert -5.0 <= math.degrees(trim.delta_trim_rad) <= -3.0
    assert trim.thrust_n == pytest.approx(11.0, abs=0.5)  # notes §3: ~11 N at 80 ft/s
    assert 0.0 < trim.throttle < 1.0


def test_plant_protocol_and_heavier_airframe_trims_higher() -> None:
    heavy = UltraStick120(default_aero(), mass=replace(ULTRASTICK_MASS, mass_kg=9.0))
    assert isinstance(heavy, Plant)
    assert heavy.trim(V, H).alpha_rad > default_trim(V, H).alpha_rad


def test_no_trim_below_stall_speed() -> None:
    with pytest.raises(TrimError, match="no level trim"):
        default_plant().trim(8.0, H)
