"""The residuals' local cross-power (covariance "residual_local") is honest in gusts.

A gust is a disturbance that enters the airframe, not the sensors: its response in q and a_z
is coloured (shaped by the short period) and shared by both channels. Here it is the LOES's own
response to low-passed white noise, added to a 1-degree multisine record with the sensor noise.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter

from groundtune.core.es_covariance import noise_cross
from groundtune.core.excitation import ExcitationSignal, ExcitationSpec, generate
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.core.loop_noise import local_residual_cross
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import ScenarioError
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

THETA = closed_loop_theta(-0.05, 0.06)
BAND = (0.2, 2.0)
SPEC = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND)
GUST_RAD = 0.001  # rms of the gust as a stick-equivalent input [rad], corner 1 Hz


def _clean() -> ShortPeriodRecord:
    return simulate_loes(THETA, TAU_TRUE_S, generate(SPEC, 0.001), dt_s=0.02, lead_s=1.0,
                         tail_s=1.0, gains=(-0.05, 0.06))


def _gusty(clean: ShortPeriodRecord, rng: np.random.Generator) -> ShortPeriodRecord:
    t = np.arange(0.0, float(clean.t_s[-1]) + 1e-9, 0.001)
    pole = math.exp(-2.0 * math.pi * 1.0 * 0.001)
    g = lfilter([1.0 - pole], [1.0, -pole], rng.standard_normal(t.size))
    gust = simulate_loes(THETA, 0.0, ExcitationSignal(t, GUST_RAD * g / np.std(g), SPEC),
                         dt_s=0.02, lead_s=0.0, tail_s=0.0)
    rec = add_noise(clean, NoiseLevels(), rng)
    n = rec.t_s.size
    return replace(rec, q_rad_s=rec.q_rad_s + gust.q_rad_s[:n], az_g=rec.az_g + gust.az_g[:n])


def _coverage(covariance: str, runs: int) -> tuple[np.ndarray, np.ndarray]:
    """(+-2 sigma coverage, sigma / scatter) of zeta and omega_n over ``runs`` gusty records."""
    clean, rng, truth = _clean(), np.random.default_rng(7), zeta_omega_n(THETA)
    err, sig = [], []
    for _ in range(runs):
        idn = identify(_gusty(clean, rng), IdentifyOptions(
            band_hz=BAND, method="frequency_response", covariance=covariance, phugoid=False))
        err.append(idn.metrics.values / truth - 1.0)
        sig.append(np.sqrt(np.diag(idn.metrics.cov)) / truth)
    e, s = np.asarray(err), np.asarray(sig)
    return np.mean(np.abs(e) <= 2.0 * s, axis=0), np.sqrt(np.mean(s**2, axis=0)) / e.std(axis=0)


def test_local_residual_covariance_covers_the_truth_in_gusts() -> None:
    """Measured (60 runs): coverage 0.98 / 0.93, sigma / scatter 1.13 / 0.94; the sensor
    noise through the loop gives 0.77 / 0.65 (sigma 0.5x the scatter)."""
    coverage, ratio = _coverage("residual_local", 30)
    assert np.all(coverage >= 0.85), coverage
    assert np.all((ratio > 0.75) & (ratio < 1.4)), ratio
    _, sensor_ratio = _coverage("sensor", 20)
    assert np.all(sensor_ratio < 0.7), sensor_ratio  # the gusts are not sensor noise


def test_local_cross_power_recovers_a_coloured_correlated_spectrum() -> None:
    """Per bin: the power that varies across the grid, and the channels' correlation."""
    rng = np.random.default_rng(3)
    m, trials = 40, 400
    power = np.linspace(1.0, 4.0, m)  # coloured
    rho = 0.8  # q and a_z share the gust
    acc = np.zeros((m, 2, 2), dtype=np.complex128)
    for _ in range(trials):
        a, b = ((rng.standard_normal((m, 2)) @ [1.0, 1j]) / math.sqrt(2.0) for _ in range(2))
        r = np.column_stack([a, rho * a + math.sqrt(1 - rho**2) * b]) * np.sqrt(power)[:, None]
        acc += local_residual_cross(r, fitted=0.0, half_width=2)
    est = acc / trials
    inner = slice(2, m - 2)  # the ends average fewer bins of a sloped spectrum
    assert np.allclose(est[inner, 0, 0].real, power[inner], rtol=0.06)
    assert np.allclose(est[inner, 1, 1].real, power[inner], rtol=0.06)
    assert np.allclose(est[inner, 0, 1].real / power[inner], rho, atol=0.05)
    assert np.all(np.abs(est[:, 0, 1].imag) < 0.1 * power)


def test_fitted_parameters_scale_the_power_up() -> None:
    r = np.ones((10, 2), dtype=np.complex128)
    assert local_residual_cross(r, fitted=0.0)[0, 0, 0].real == pytest.approx(1.0)
    assert local_residual_cross(r, fitted=8.0)[0, 0, 0].real == pytest.approx(40.0 / 32.0)


def test_residual_local_is_the_frequency_response_methods_only() -> None:
    IdentifyOptions(method="frequency_response", covariance="residual_local")
    with pytest.raises(ScenarioError, match="frequency-response"):
        IdentifyOptions(method="equation_error", covariance="residual_local")


def test_white_residual_power_is_the_bins_complex_power_as_the_local_one() -> None:
    """``noise = "residual"`` and ``"residual_local"`` read the same convention: a bin's complex
    noise of power P (real and imaginary parts P / 2) gives P (before 2026-12-22 the white one
    gave P / 2, and its sigma was 1/sqrt(2) of what the residuals say)."""
    rng = np.random.default_rng(5)
    m, trials, power = 60, 300, np.array([2.0, 0.5])
    white = np.zeros(2)
    local = np.zeros(2)
    for _ in range(trials):
        r = ((rng.standard_normal((m, 2)) + 1j * rng.standard_normal((m, 2))) / math.sqrt(2.0)
             * np.sqrt(power))
        white += np.diagonal(noise_cross(None, r, r, 0, "residual")[0]).real  # type: ignore[arg-type]
        local += np.diagonal(noise_cross(None, r, r, 0, "residual_local").mean(axis=0)).real  # type: ignore[arg-type]
    # 7 nonlinear parameters share the 2 M C real residuals: both scale up by about 1 + 7 / 240
    assert np.allclose(white / trials, power * 2 * m / (2 * m - 3.5), rtol=0.03)
    assert np.allclose(white / trials, local / trials, rtol=0.03)
