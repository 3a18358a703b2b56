"""Sensor noise: seeded, of the configured size, with biases; the SAS law and the pilot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_bridge.config import DEFAULT_SENSOR_SIGMA, SimConfig
from sitl_bridge.fcs.pilot import ScriptedPilot
from sitl_bridge.fcs.sas import SasGains, sas_command
from sitl_bridge.fcs.turbulence import DrydenTurbulence, dryden_scales
from sitl_bridge.sim import Simulation

CHANNELS = ("alpha_rad", "q_rad_s", "az_g", "airspeed_m_s", "pitch_rad")


def _samples(seed: int, noise: float = 1.0, seconds: float = 4.0,
             biases: tuple[tuple[str, float], ...] = ()) -> np.ndarray:
    # outer loops off: they would feed the noise back into the airframe
    sim = Simulation(SimConfig(noise_scale=noise, sensor_biases=biases, autothrottle=False,
                               safety_pilot=False), seed=seed)
    sim.start_recording()
    sim.advance(seconds)
    return np.array([[getattr(s, c) for c in CHANNELS] for s in sim.stop_recording()])


def test_same_seed_same_noise_different_seed_different() -> None:
    a, b, c = _samples(7), _samples(7), _samples(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_noise_size_and_bias() -> None:
    clean = _samples(0, noise=0.0, seconds=20.0)
    noisy = _samples(5, noise=1.0, seconds=20.0, biases=(("alpha_rad", 0.01),))
    err = noisy - clean  # gains are zero: the noise does not feed back
    sigma = np.array([DEFAULT_SENSOR_SIGMA[c] for c in CHANNELS])
    assert np.allclose(err.std(axis=0) / sigma, 1.0, atol=0.12)
    assert err[:, 0].mean() == pytest.approx(0.01, abs=4 * sigma[0] / math.sqrt(len(err)))


def test_sas_law_signs() -> None:
    g = SasGains(k_alpha=-0.04, k_q=0.05)
    cmd = sas_command(0.01, 0.06, 0.2, g, alpha_trim_rad=0.04, delta_trim_rad=-0.06)
    assert cmd == pytest.approx(-0.06 + 0.01 + 0.04 * 0.02 - 0.05 * 0.2)


def test_pilot_interpolates_and_is_zero_outside() -> None:
    p = ScriptedPilot()
    p.held_rad = 0.1
    p.start(1.0, [0.0, 0.5, 1.0], [0.0, 1.0, 0.0])
    assert p.stick(0.5) == pytest.approx(0.1)
    assert p.stick(1.25) == pytest.approx(0.6)
    assert p.stick(1.5) == pytest.approx(1.1)
    assert p.stick(2.5) == pytest.approx(0.1)
    assert p.active(1.9) and not p.active(2.1)


def test_dryden_scales_at_1000_ft() -> None:
    s_uv, s_w, l_uv, l_w = dryden_scales(2.0, 304.8)
    assert (s_uv, s_w) == pytest.approx((0.2, 0.2), rel=1e-3)  # notes §4
    assert (l_uv, l_w) == pytest.approx((304.8, 304.8), rel=1e-3)


def test_dryden_gust_size_and_seed() -> None:
    def run(seed: int) -> np.ndarray:
        turb = DrydenTurbulence(2.0, 304.8, 24.384, 1.917, 0.02, np.random.default_rng(seed))
        return np.array([turb.step() for _ in range(40000)])

    a = run(1)
    assert np.array_equal(a, run(1))
    assert not np.allclose(a, run(2))
    assert np.allclose(a[:, :3].std(axis=0), 0.2, rtol=0.3)


def test_turbulence_moves_the_aircraft_and_is_seeded() -> None:
    def run(seed: int) -> np.ndarray:
        sim = Simulation(SimConfig(noise_scale=0.0, turbulence_w20_m_s=2.0), seed=seed)
        sim.start_recording()
        sim.advance(2.0)
        return np.array([s.alpha_rad for s in sim.stop_recording()])

    a = run(3)
    assert np.array_equal(a, run(3))
    assert np.ptp(a) > 1e-3
    assert not np.allclose(a, run(4))
