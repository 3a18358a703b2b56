"""Finite Fourier transform: analytic integrals, chirp-z, recursive form, grid checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.fourier import (
    RecursiveFourier,
    check_grid,
    finite_fourier,
    harmonic_grid,
    uniform_grid,
    white_noise_sigma,
)
from groundtune.errors import DataError


def _laplace_segment(s: np.ndarray, t_end: float) -> np.ndarray:
    """integral_0^T exp(-s t) dt, analytic (s may be 0)."""
    small = np.abs(s) < 1e-12
    safe = np.where(small, 1.0, s)
    return np.where(small, t_end, (1.0 - np.exp(-safe * t_end)) / safe)


def _damped_case(dt: float, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """h = exp(-0.3 t) cos(2 pi 0.7 t) + 0.5 and its exact transform on 0..Nyquist."""
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    a, w0 = 0.3, 2.0 * np.pi * 0.7
    h = np.exp(-a * t) * np.cos(w0 * t) + 0.5
    f = uniform_grid(0.0, 0.5 / dt, 0.04)
    w = 2.0 * np.pi * f
    exact = 0.5 * (
        _laplace_segment(a + 1j * (w - w0), t[-1]) + _laplace_segment(a + 1j * (w + w0), t[-1])
    ) + 0.5 * _laplace_segment(1j * w, t[-1])
    return h, f, exact


@pytest.mark.parametrize("dt", [0.02, 0.01, 0.005])
def test_damped_cosine_matches_analytic_integral_up_to_nyquist(dt: float) -> None:
    h, f, exact = _damped_case(dt, 20.0)
    value = finite_fourier(h, dt, f)
    rel = np.abs(value - exact) / np.abs(exact)
    assert np.max(rel) <= 1e-5


def test_uncorrected_sum_is_much_worse_than_corrected() -> None:
    h, f, exact = _damped_case(0.02, 20.0)
    rel_raw = np.abs(finite_fourier(h, 0.02, f, corrected=False) - exact) / np.abs(exact)
    assert np.max(rel_raw) > 1e-2


def test_cubic_polynomial_integral_on_both_correction_branches() -> None:
    dt, n = 0.01, 1001
    t = np.arange(n) * dt
    x = 1.0 - 2.0 * t + 0.3 * t**2 - 0.02 * t**3
    f = uniform_grid(0.05, 5.0, 0.05)  # theta from 0.003 (series) to 0.31 (closed form)
    s = 1j * 2.0 * np.pi * f
    T = t[-1]
    e = np.exp(-s * T)
    # integral of t^k exp(-s t) over [0, T] by repeated integration by parts
    i0 = (1.0 - e) / s
    i1 = (i0 - T * e) / s
    i2 = (2.0 * i1 - T**2 * e) / s
    i3 = (3.0 * i2 - T**3 * e) / s
    exact = i0 - 2.0 * i1 + 0.3 * i2 - 0.02 * i3
    rel = np.abs(finite_fourier(x, dt, f) - exact) / np.abs(exact)
    assert np.max(rel) <= 1e-5


def test_several_columns_transform_independently() -> None:
    h, f, exact = _damped_case(0.02, 20.0)
    both = finite_fourier(np.column_stack([h, 2.0 * h]), 0.02, f)
    assert both.shape == (f.size, 2)
    np.testing.assert_allclose(both[:, 1], 2.0 * exact, rtol=2e-5)


def test_recursive_equals_batch_rectangle_rule() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((700, 3))
    f = uniform_grid(0.1, 2.0, 0.05)
    batch = finite_fourier(x, 0.02, f, corrected=False)
    rec = RecursiveFourier(f, 0.02, n_signals=3)
    for row in x:
        rec.update(row)
    assert rec.count == 700
    assert np.max(np.abs(rec.value - batch)) <= 1e-10 * np.max(np.abs(batch))


def test_chirp_z_equals_direct_sum() -> None:
    rng = np.random.default_rng(4)
    x = rng.standard_normal(500)
    dt = 0.02
    f = uniform_grid(0.3, 3.1, 0.1)
    t = np.arange(500) * dt
    direct = dt * np.exp(-1j * 2.0 * np.pi * np.outer(f, t)) @ x
    np.testing.assert_allclose(finite_fourier(x, dt, f, corrected=False), direct, atol=1e-10)


def test_non_uniform_grid_is_rejected() -> None:
    with pytest.raises(DataError, match="uniform"):
        finite_fourier(np.ones(100), 0.02, np.array([0.1, 0.2, 0.35, 0.4]))


def test_f_max_above_nyquist_is_rejected() -> None:
    with pytest.raises(DataError, match="Nyquist"):
        finite_fourier(np.ones(100), 0.02, uniform_grid(1.0, 26.0, 1.0))


def test_too_few_samples_rejected() -> None:
    with pytest.raises(DataError, match="8 samples"):
        finite_fourier(np.ones(5), 0.02, uniform_grid(1.0, 2.0, 1.0))


def test_harmonic_grid_is_multiples_of_inverse_duration() -> None:
    g = harmonic_grid(0.1, 2.0, 12.0)
    np.testing.assert_allclose(g * 12.0, np.round(g * 12.0), atol=1e-9)
    assert g[0] >= 0.1 and g[-1] <= 2.0 and g.size == 23


@given(
    f_min=st.floats(0.0, 5.0),
    span=st.floats(0.1, 10.0),
    n=st.integers(2, 200),
)
def test_any_uniform_grid_below_nyquist_is_accepted(f_min: float, span: float, n: int) -> None:
    grid = np.linspace(f_min, f_min + span, n)
    check_grid(grid, 0.5 / (f_min + span))


@given(bump=st.floats(0.05, 0.45), index=st.integers(1, 8))
def test_any_perturbed_grid_is_rejected(bump: float, index: int) -> None:
    grid = np.linspace(0.1, 1.0, 10)
    grid[index] += bump * 0.1
    with pytest.raises(DataError):
        check_grid(grid, 0.02)


def test_white_noise_sigma_is_read_from_the_upper_spectrum() -> None:
    dt = 0.02
    t = np.arange(601) * dt
    smooth = 0.05 * np.sin(2.0 * np.pi * 0.8 * t) + 0.02 * t  # in-band signal plus a ramp
    rng = np.random.default_rng(8)
    sigma = 0.003
    estimate = white_noise_sigma(smooth + sigma * rng.standard_normal(t.size), dt)
    assert abs(estimate / sigma - 1.0) < 0.1
    assert white_noise_sigma(smooth, dt) < 0.05 * sigma  # slope-mismatch leakage only
