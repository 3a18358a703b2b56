"""Actuator lag, transport delay, rate and position limits, recovered by regression on
simulated stick→elevator responses (gains zero, no noise, sensors at the RK4 rate)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation

CFG = SimConfig(noise_scale=0.0, sensor_rate_hz=400.0,
                stop_on_departure=False)  # the 40° step tumbles the airframe (α < -30°)


def _step_response(amplitude_rad: float, t_start: float = 0.2, span: float = 0.4
                   ) -> tuple[np.ndarray, np.ndarray, Simulation]:
    sim = Simulation(CFG)
    sim.advance(t_start)  # the FCS sample at t_start has already run
    sim.start_input(np.array([0.0, 10.0]), np.array([amplitude_rad, amplitude_rad]))
    sim.start_recording()
    sim.advance(span)
    s = sim.stop_recording()
    t = np.array([x.t_s for x in s])
    d = np.array([x.delta_rad for x in s]) - sim.trim.delta_trim_rad
    return t, d, sim


def test_lag_and_transport_delay_by_regression() -> None:
    amp = math.radians(1.0)  # small: no rate limiting (amp / tau = 50 deg/s)
    t, d, _ = _step_response(amp)

    def model(p: np.ndarray) -> np.ndarray:
        t_on, tau, gain = p
        x = np.clip(t - t_on, 0.0, None)
        return gain * (1.0 - np.exp(-x / tau))

    fit = least_squares(lambda p: model(p) - d, x0=[0.23, 0.03, amp * 0.8])
    t_on, tau, gain = fit.x
    first_fcs_sample = 0.22  # the FCS sees the stick at its next sample
    assert t_on - first_fcs_sample == pytest.approx(CFG.transport_delay_s, abs=3e-4)
    assert tau == pytest.approx(0.020, abs=3e-4)
    assert gain == pytest.approx(amp, rel=1e-3)


def test_equivalent_delay_at_50hz_is_paper_value() -> None:
    sim = Simulation(CFG)
    f = 0.5
    tt = np.linspace(0.0, 6.0, 6001)
    sim.start_input(tt, math.radians(0.5) * np.sin(2 * math.pi * f * tt))
    sim.advance(2.0)
    sim.start_recording()
    sim.advance(4.0)
    s = sim.stop_recording()[:-1]  # two whole periods
    t = np.array([x.t_s for x in s]) - 0.0
    d = np.array([x.delta_rad for x in s]) - sim.trim.delta_trim_rad
    w = 2 * math.pi * f
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(basis, d, rcond=None)[0]
    delay = math.atan2(-b, a) / w
    assert delay == pytest.approx(0.049, abs=1e-3)
    assert CFG.equivalent_delay_s == pytest.approx(0.049, abs=1e-12)


def test_rate_limit_by_regression() -> None:
    amp = math.radians(15.0)
    t, d, _ = _step_response(amp)
    mid = (d > 0.1 * amp) & (d < 0.6 * amp)
    slope = np.polyfit(t[mid], d[mid], 1)[0]
    assert slope == pytest.approx(math.radians(150.0), rel=2e-3)
    assert d[-1] == pytest.approx(amp, rel=1e-3)


def test_position_limit() -> None:
    t, d, sim = _step_response(math.radians(40.0), span=0.6)
    final = d[-1] + sim.trim.delta_trim_rad
    assert final == pytest.approx(math.radians(25.0), abs=1e-6)
    assert np.max(d + sim.trim.delta_trim_rad) <= math.radians(25.0) + 1e-9
