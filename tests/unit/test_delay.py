"""Delay estimation stick -> elevator against known delays."""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.delay import cross_correlation_lag, estimate_delay, held_delay
from groundtune.core.excitation import ExcitationSpec, generate, sample
from groundtune.core.fourier import finite_fourier, harmonic_grid
from groundtune.errors import IdentificationError

DT = 0.02
T_RECORD = 12.0


def _stick_and_elevator(tau_s: float, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    exc = generate(ExcitationSpec("multisine", 0.05, 10.0, 0.1, 2.0), 0.001)
    t = np.arange(int(round(T_RECORD / DT)) + 1) * DT
    return sample(exc, t - 1.0), gain * sample(exc, t - 1.0 - tau_s)


def _estimate(eta: np.ndarray, delta: np.ndarray):  # type: ignore[no-untyped-def]
    f = harmonic_grid(0.1, 2.0, T_RECORD)
    ef, df = finite_fourier(eta, DT, f), finite_fourier(delta, DT, f)
    start = cross_correlation_lag(eta, delta, DT, 0.5)
    return estimate_delay(ef, df, f, start)


@pytest.mark.parametrize("tau", [0.0, 0.013, 0.049, 0.21])
def test_noise_free_pure_delay_is_recovered(tau: float) -> None:
    est = _estimate(*_stick_and_elevator(tau))
    assert abs(est.tau_s - tau) < 1e-4  # requirement: 1 ms
    assert abs(est.gain - 1.0) < 1e-3
    assert est.estimated


def test_gain_is_absorbed_and_reported() -> None:
    est = _estimate(*_stick_and_elevator(0.049, gain=0.8))
    assert abs(est.tau_s - 0.049) < 1e-4
    assert abs(est.gain - 0.8) < 1e-3


def test_cross_correlation_finds_integer_shift() -> None:
    eta, _ = _stick_and_elevator(0.0)
    delta = np.concatenate([np.zeros(7), eta[:-7]])
    assert abs(cross_correlation_lag(eta, delta, DT, 0.5) - 7 * DT) < 0.5 * DT


def test_noisy_standard_error_is_honest() -> None:
    rng = np.random.default_rng(5)
    eta, delta = _stick_and_elevator(0.049)
    taus, ses = [], []
    for _ in range(150):
        est = _estimate(eta, delta + 0.004 * rng.standard_normal(delta.size))
        taus.append(est.tau_s)
        ses.append(est.se_s)
    sd = float(np.std(taus, ddof=1))
    assert abs(np.mean(taus) - 0.049) < 3.0 * sd / np.sqrt(150) + 1e-5
    assert 0.75 < np.mean(ses) / sd < 1.3


def test_zero_stick_is_refused() -> None:
    f = harmonic_grid(0.1, 2.0, T_RECORD)
    zero = np.zeros(f.size, complex)
    with pytest.raises(IdentificationError, match="no power"):
        estimate_delay(zero, zero + 1.0, f, 0.0)


def test_held_delay_has_no_uncertainty() -> None:
    held = held_delay(0.05)
    assert held.tau_s == 0.05 and held.se_s == 0.0 and not held.estimated
    with pytest.raises(IdentificationError):
        held_delay(float("nan"))


# --- a delay estimate that cannot run away (issue #14, item 5) ---------------------------------


def _stick_elevator(gain: float, tau_s: float) -> tuple:  # type: ignore[type-arg]
    import math as _m

    from groundtune.core.excitation import ExcitationSpec, generate, sample
    from groundtune.core.fourier import finite_fourier, harmonic_grid

    spec = ExcitationSpec("multisine", _m.radians(1.0), 10.0, 0.2, 2.0)
    sig = generate(spec, 0.001)
    t = np.arange(0.0, 12.0 + 1e-9, 0.02)
    eta = sample(sig, t - 1.0)
    delta = gain * sample(sig, t - 1.0 - tau_s)
    freq = harmonic_grid(0.2, 2.0, float(t[-1]))
    spectra = finite_fourier(np.column_stack([eta, delta]), 0.02, freq)
    return eta, delta, spectra[:, 0], spectra[:, 1], freq


@pytest.mark.parametrize("gain", [-1.0, -0.68])
def test_negatively_correlated_record_stays_in_its_window(gain: float) -> None:
    """Elevator = -K * delayed stick: the start is the |correlation| peak, tau and K correct."""
    from groundtune.core.delay import cross_correlation_lag, estimate_delay

    eta, delta, eta_f, delta_f, freq = _stick_elevator(gain, 0.05)
    start = cross_correlation_lag(eta, delta, 0.02, 0.5)
    assert abs(start - 0.05) < 0.01
    est = estimate_delay(eta_f, delta_f, freq, start, eta_samples=eta - eta[0], dt_s=0.02)
    assert abs(est.tau_s - 0.05) < 1e-4 and abs(est.gain - gain) < 1e-3
    half = 0.25 / freq[-1]
    assert start - half <= est.tau_s <= start + half
    # the declared sign gives the same start; the wrong declared sign does not find the peak
    assert cross_correlation_lag(eta, delta, 0.02, 0.5, sign=-1) == pytest.approx(start)
    assert abs(cross_correlation_lag(eta, delta, 0.02, 0.5, sign=1) - 0.05) > 0.01


def test_delay_free_record() -> None:
    from groundtune.core.delay import cross_correlation_lag, estimate_delay

    eta, delta, eta_f, delta_f, freq = _stick_elevator(1.0, 0.0)
    start = cross_correlation_lag(eta, delta, 0.02, 0.5)
    est = estimate_delay(eta_f, delta_f, freq, start, eta_samples=eta - eta[0], dt_s=0.02)
    assert abs(est.tau_s) < 1e-4 and abs(est.gain - 1.0) < 1e-4


@pytest.mark.parametrize("start_s", [0.0, 0.1, 0.3])
def test_delay_without_interior_minimum_is_refused(start_s: float) -> None:
    """An elevator that does not follow the stick (a slow drift only): J(tau) has no interior
    minimum in the window, and the estimate is refused with the cost named, not returned."""
    from groundtune.core.delay import estimate_delay
    from groundtune.errors import IdentificationError

    eta, _, eta_f, _, freq = _stick_elevator(1.0, 0.0)
    t = np.arange(eta.size) * 0.02
    drift = 0.01 + 1e-6 * t
    delta_f = finite_fourier(drift, 0.02, freq)
    with pytest.raises(IdentificationError, match=r"J\(tau\).*no interior minimum"):
        estimate_delay(eta_f, delta_f, freq, start_s)
