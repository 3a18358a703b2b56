"""Outer loops: autothrottle (PI airspeed/energy hold) and the between-maneuver safety pilot."""

from __future__ import annotations

import math

import pytest

from sitl_bridge.fcs.outer import Autothrottle, AutothrottleSpec, SafetyPilot, SafetyPilotSpec

DT = 0.02


def test_autothrottle_adds_power_when_slow_and_integrates_out_the_error() -> None:
    at = Autothrottle(AutothrottleSpec(energy_weight=0.0), 24.0, 300.0, 0.3, DT)
    first = at.update(23.0, 300.0)
    assert 0.3 < first < 0.3 + 0.05  # lagged: less than the proportional step at once
    for _ in range(500):  # 10 s at a constant 1 m/s deficit: the integral keeps adding
        thr = at.update(23.0, 300.0)
    p_only = 0.3 + AutothrottleSpec().kp * 1.0
    assert thr > p_only + 0.5 * AutothrottleSpec().ki * 1.0 * 10.0


def test_autothrottle_energy_term_and_saturation() -> None:
    low = Autothrottle(AutothrottleSpec(energy_weight=1.0), 24.0, 300.0, 0.3, DT)
    for _ in range(100):
        thr = low.update(24.0, 290.0)  # right speed, 10 m low: power up
    assert thr > 0.31
    sat = Autothrottle(AutothrottleSpec(), 24.0, 300.0, 0.3, DT)
    for _ in range(5000):
        assert 0.0 <= sat.update(10.0, 300.0) <= 1.0
    for _ in range(250):  # anti-windup: back below full soon after the error reverses
        thr = sat.update(30.0, 300.0)
    assert thr < 1.0


def test_safety_pilot_sign_freeze_fade_and_release() -> None:
    sp = SafetyPilot(SafetyPilotSpec(), math.radians(2.0), 300.0, DT, 24.0)
    spec = SafetyPilotSpec()
    assert sp.update(0.0, math.radians(2.3), 301.0, 24.2) == 0.0  # inside the deadbands
    for _ in range(200):  # nose 2 deg high: push (positive stick), k_theta * (error - band)
        stick = sp.update(0.0, math.radians(4.0), 300.0, 24.0)
    expected = spec.k_theta * (math.radians(2.0) - spec.theta_deadband_rad)
    assert stick == pytest.approx(expected, rel=0.01)
    sp.freeze_until(10.0)
    assert sp.frozen(5.0) and not sp.frozen(10.0)
    faded = [sp.update(0.02 * k, math.radians(20.0), 0.0, 0.0) for k in range(1, 51)]
    assert faded[-1] == pytest.approx(stick * math.exp(-1.0), rel=0.02)  # fades, ignores sensors
    after = sp.update(10.0, math.radians(4.0), 300.0, 24.0)
    assert abs(after - faded[-1]) < 0.1 * stick  # no step on release
    held = SafetyPilot(SafetyPilotSpec(fade_tau_s=0.0), 0.0, 300.0, DT, 24.0)
    held.stick_rad = 0.01
    held.freeze_until(1.0)
    assert held.update(0.5, 1.0, 0.0, 0.0) == 0.01
