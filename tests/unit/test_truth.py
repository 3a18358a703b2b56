"""Truth oracle: deterministic, seed-independent, the centre of the noisy identifier's scatter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import IdentifyOptions, identify
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation, fly_maneuver
from sitl_bridge.truth import _truth_cached, closed_loop_response, truth

EXC = ExcitationSpec("multisine", math.radians(1.0), 10.0, 0.3, 2.0)
OPEN = IdentifyOptions(band_hz=(0.3, 2.0))
HELD = IdentifyOptions(band_hz=(0.3, 2.0), tau_s=0.049)
PAPER_GAINS = (-0.038, 0.044)


def test_deterministic_and_independent_of_noise_settings() -> None:
    a = truth(*PAPER_GAINS, excitation=EXC, options=HELD)
    _truth_cached.cache_clear()
    b = truth(*PAPER_GAINS, excitation=EXC, options=HELD,
              config=SimConfig(noise_scale=3.0, turbulence_w20_m_s=5.0, k_alpha=1.0,
                               sensor_biases=(("alpha_rad", 0.02),)))
    assert a.metrics == b.metrics and a.theta == b.theta
    assert truth(*PAPER_GAINS, excitation=EXC, options=HELD) is b  # cached


def test_gains_move_the_truth_and_open_loop_is_the_calibration() -> None:
    base = truth(0.0, 0.0, excitation=EXC, options=OPEN)
    sas = truth(*PAPER_GAINS, excitation=EXC, options=HELD)
    assert base.open_loop.short_period.omega_n == pytest.approx(7.30, abs=0.05)
    assert base.tau_s == pytest.approx(0.049, abs=2e-3)  # stick -> elevator, open loop
    assert sas.omega_n < base.omega_n - 1.0 and sas.zeta < base.zeta  # k_q > 0 destabilises
    assert base.fr_match.cost < 0.1 and sas.fr_match.cost < 0.1  # 2nd order + delay fits


def test_closed_loop_response_matches_simulation() -> None:
    cfg = SimConfig(noise_scale=0.0, k_alpha=PAPER_GAINS[0], k_q=PAPER_GAINS[1])
    f = 1.0
    sim = Simulation(cfg)
    tt = np.linspace(0.0, 12.0, 4801)
    sim.start_input(tt, math.radians(0.05) * np.sin(2 * math.pi * f * tt))
    sim.advance(8.0)  # transients (phugoid) largely gone at this frequency
    sim.start_recording()
    sim.advance(4.0)
    s = sim.stop_recording()[:-1]
    t = np.array([x.t_s for x in s])
    q = np.array([x.q_rad_s for x in s])
    basis = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t),
                             np.ones_like(t), t])
    a, b = np.linalg.lstsq(basis, q, rcond=None)[0][:2]
    measured = complex(a, b) / math.radians(0.05) * np.exp(-1j * 0.0)  # q = Im[G e^{jwt}]
    _, g_q = closed_loop_response(cfg, np.array([2 * math.pi * f]))
    assert abs(measured) == pytest.approx(abs(g_q[0]), rel=0.03)
    assert np.angle(measured * 1j) == pytest.approx(np.angle(g_q[0] * 1j), abs=0.05)


@pytest.mark.slow
@pytest.mark.parametrize(("gains", "options"), [((0.0, 0.0), OPEN), (PAPER_GAINS, HELD)])
def test_noisy_identifier_scatters_around_truth(gains: tuple[float, float],
                                                options: IdentifyOptions) -> None:
    # noise_scale 0.3: errors-in-variables bias (∝ sigma²) ~0.1 %, well below the scatter test
    ref = truth(*gains, excitation=EXC, options=options)
    est = np.array([
        identify(fly_maneuver(Simulation(SimConfig(noise_scale=0.3, k_alpha=gains[0],
                                                   k_q=gains[1]), seed=seed), EXC),
                 options).metrics.values
        for seed in range(10)])
    assert np.ptp(est, axis=0).min() > 0.0  # the seeds do differ
    mean, se = est.mean(axis=0), est.std(axis=0, ddof=1) / math.sqrt(len(est))
    truth_vals = np.array(ref.metrics)
    assert np.all(np.abs(mean - truth_vals) < 3.0 * se + 0.003 * truth_vals)
    fr = np.array([ref.fr_match.zeta, ref.fr_match.omega_n])  # another "truth" is rejected
    assert np.any(np.abs(mean - fr) > 6.0 * se + 0.003 * truth_vals)
