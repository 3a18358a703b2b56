"""Axis conversions round-trip and preserve length; air data inverts the velocity."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_bridge.model.frames import air_data, body_to_stability, stability_to_body

finite = st.floats(-100.0, 100.0)
angle = st.floats(-1.5, 1.5)


@given(finite, finite, finite, angle)
def test_stability_body_round_trip(x: float, y: float, z: float, alpha: float) -> None:
    back = body_to_stability(*stability_to_body(x, y, z, alpha), alpha)
    assert back == pytest.approx((x, y, z), abs=1e-9)
    b = stability_to_body(x, y, z, alpha)
    assert math.hypot(*b) == pytest.approx(math.hypot(x, y, z), abs=1e-9)


def test_lift_and_drag_in_body_axes() -> None:
    # lift (−z_s) at alpha tilts forward in body axes: X_b = L sin(alpha)
    fx, _, fz = stability_to_body(-0.1, 0.0, -1.0, 0.2)
    assert fx == pytest.approx(-0.1 * math.cos(0.2) + math.sin(0.2))
    assert fz == pytest.approx(-0.1 * math.sin(0.2) - math.cos(0.2))


@given(st.floats(5.0, 60.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_air_data_inverts_velocity(v: float, alpha: float, beta: float) -> None:
    u = v * math.cos(alpha) * math.cos(beta)
    w = v * math.sin(alpha) * math.cos(beta)
    side = v * math.sin(beta)
    assert air_data(u, side, w) == pytest.approx((v, alpha, beta), abs=1e-9)
