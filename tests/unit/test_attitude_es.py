"""core.attitude_es: theta/theta_cmd second-order equivalent system with delay."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lsim

from groundtune.core.attitude_es import (
    AttitudeEsOptions,
    AttitudeRecord,
    identify_attitude_es,
    zeta_omega_n_of_denominator,
)
from groundtune.core.excitation import ExcitationSpec, generate, sample
from groundtune.errors import DataError, IdentificationError


def _simulate(zeta: float, wn: float, tau: float, gain: float = 0.97, *, lead: float = 1.5,
              duration: float = 12.0, tail: float = 1.5, dt: float = 0.02,
              theta0: float = 0.0, noise: float = 0.0, seed: int = 0) -> AttitudeRecord:
    """The record of an exact second-order loop: fine-step simulation, samples at dt."""
    sig = generate(ExcitationSpec("multisine", np.radians(3.0), duration, 0.1, 2.5), 0.002)
    fine = np.arange(0.0, lead + duration + tail + 1e-9, 0.001)
    u = np.array([float(sample(sig, t - lead)) for t in fine])
    u_delayed = np.interp(fine - tau, fine, u, left=0.0)
    num, den = [gain * wn * wn], [1.0, 2.0 * zeta * wn, wn * wn]
    _, y, _ = lsim((num, den), u_delayed, fine, X0=[0.0, theta0 / (gain * wn * wn)])
    idx = np.arange(0, fine.size, int(round(dt / 0.001)))
    rng = np.random.default_rng(seed)
    theta = y[idx] + noise * rng.standard_normal(idx.size)
    return AttitudeRecord(fine[idx], u[idx], theta)


@pytest.mark.parametrize("zeta,wn,tau", [(0.7, 4.0, 0.08), (0.45, 6.0, 0.05), (1.2, 3.0, 0.12)])
def test_noise_free_recovers_the_system(zeta: float, wn: float, tau: float) -> None:
    idn = identify_attitude_es(_simulate(zeta, wn, tau))
    z, w = idn.metrics.values
    assert z == pytest.approx(zeta, rel=2e-3)
    assert w == pytest.approx(wn, rel=2e-3)
    assert idn.delay.tau_s == pytest.approx(tau, abs=2e-3)
    assert idn.loes.gain == pytest.approx(0.97, rel=2e-3)


def test_record_not_starting_at_rest_is_unbiased() -> None:
    """The finite-record terms absorb a non-zero initial state (a settling transient)."""
    idn = identify_attitude_es(_simulate(0.6, 5.0, 0.06, theta0=np.radians(2.0), lead=0.0,
                                         tail=0.0))
    assert idn.metrics.values[0] == pytest.approx(0.6, rel=5e-3)
    assert idn.metrics.values[1] == pytest.approx(5.0, rel=5e-3)


def test_noisy_covariance_covers_the_truth() -> None:
    """Reported 2-sigma bands on zeta and omega_n cover the truth about 95 % of the time."""
    inside = np.zeros(2)
    runs = 40
    for seed in range(runs):
        idn = identify_attitude_es(_simulate(0.7, 4.0, 0.08, noise=np.radians(0.3), seed=seed))
        sig = np.sqrt(np.diag(idn.metrics.cov))
        inside += np.abs(idn.metrics.values - [0.7, 4.0]) <= 2.0 * sig
    assert np.all(inside / runs >= 0.85), inside / runs


def test_metrics_are_the_denominator_map() -> None:
    assert zeta_omega_n_of_denominator(np.array([2.0 * 0.7 * 4.0, 16.0])) == pytest.approx(
        [0.7, 4.0])
    with pytest.raises(IdentificationError, match="a0"):
        zeta_omega_n_of_denominator(np.array([1.0, -1.0]))


def test_short_record_refused_with_reason() -> None:
    rec = _simulate(0.7, 4.0, 0.08, duration=2.0, lead=0.0, tail=0.0)
    with pytest.raises(DataError, match="harmonics"):
        identify_attitude_es(rec, AttitudeEsOptions(band_hz=(0.5, 2.0)))


def test_no_command_refused() -> None:
    t = np.arange(0.0, 10.0, 0.02)
    with pytest.raises(IdentificationError, match="no power"):
        identify_attitude_es(AttitudeRecord(t, np.zeros_like(t), np.zeros_like(t)))
