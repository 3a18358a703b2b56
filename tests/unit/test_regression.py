"""Complex equation-error least squares: exact fits and honest covariances (lean Monte Carlo)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.regression import (
    bias_compensated_least_squares,
    complex_least_squares,
    cross_covariance,
    sandwich_covariance,
)
from groundtune.errors import IdentificationError


def _regressors(rng: np.random.Generator, m: int, p: int) -> np.ndarray:
    return rng.standard_normal((m, p)) + 1j * rng.standard_normal((m, p))


def _circular(rng: np.random.Generator, shape: tuple[int, ...], sigma: float) -> np.ndarray:
    """Circular complex noise with E|e|^2 = sigma^2."""
    return sigma / np.sqrt(2.0) * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape))


@given(seed=st.integers(0, 10_000), m=st.integers(4, 60), p=st.integers(1, 4))
@settings(max_examples=30)
def test_noise_free_data_are_fitted_exactly(seed: int, m: int, p: int) -> None:
    rng = np.random.default_rng(seed)
    x = _regressors(rng, m, p)
    theta = rng.uniform(-5.0, 5.0, p)
    fit = complex_least_squares(x, x @ theta)
    np.testing.assert_allclose(fit.theta, theta, rtol=1e-9, atol=1e-9)
    assert fit.s2 < 1e-20
    assert fit.dof == 2 * m - p


def test_conventional_standard_errors_match_monte_carlo_scatter() -> None:
    rng = np.random.default_rng(11)
    m, p, sigma, runs = 40, 3, 0.3, 600
    x = _regressors(rng, m, p)
    theta = np.array([1.0, -2.0, 0.5])
    estimates, ses = [], []
    for _ in range(runs):
        fit = complex_least_squares(x, x @ theta + _circular(rng, (m,), sigma))
        estimates.append(fit.theta)
        ses.append(np.sqrt(np.diag(fit.cov)))
    ratio = np.mean(ses, axis=0) / np.std(estimates, axis=0, ddof=1)
    # the 2M - p convention is honest; SIDPAC's M - p would give ~1.41
    assert np.all(np.abs(ratio - 1.0) < 0.1), ratio


def test_coloured_sandwich_follows_frequency_dependent_noise() -> None:
    rng = np.random.default_rng(12)
    m, runs = 60, 600
    x = _regressors(rng, m, 2)
    x[:, 0] *= np.linspace(0.2, 3.0, m)  # the first regressor lives where the noise is
    sigma = np.linspace(0.05, 1.5, m)  # residual power rising with frequency
    theta = np.array([1.0, -1.0])
    est, se_conv, se_col = [], [], []
    for _ in range(runs):
        z = x @ theta + _circular(rng, (m,), 1.0) * sigma
        fit = complex_least_squares(x, z, coloured=True)
        est.append(fit.theta)
        se_col.append(np.sqrt(np.diag(fit.cov)))
        se_conv.append(np.sqrt(np.diag(fit.cov_conventional)))
    sd = np.std(est, axis=0, ddof=1)
    ratio_col = np.mean(se_col, axis=0) / sd
    ratio_conv = np.mean(se_conv, axis=0) / sd
    assert np.all(np.abs(ratio_col - 1.0) < 0.12), ratio_col
    assert np.abs(ratio_conv[0] - 1.0) > np.abs(ratio_col[0] - 1.0)


def test_cross_covariance_of_two_equations_matches_monte_carlo() -> None:
    rng = np.random.default_rng(13)
    m, runs = 50, 600
    x = _regressors(rng, m, 2)
    a, b = np.array([1.0, 2.0]), np.array([-1.0, 0.5])
    pairs, predicted = [], []
    for _ in range(runs):
        common = _circular(rng, (m,), 0.4)
        za = x @ a + common + _circular(rng, (m,), 0.2)
        zb = x @ b - common
        fa, fb = complex_least_squares(x, za), complex_least_squares(x, zb)
        pairs.append(np.concatenate([fa.theta, fb.theta]))
        predicted.append(cross_covariance(fa, fb)[0, 0])
        joint = sandwich_covariance(
            x, np.column_stack([fa.residuals, fb.residuals]), fa.info_inverse
        )
        assert joint.shape == (4, 4)
    empirical = np.cov(np.array(pairs).T)[0, 2]
    assert empirical < 0.0
    assert abs(np.mean(predicted) / empirical - 1.0) < 0.15


def test_collinear_regressors_are_refused() -> None:
    rng = np.random.default_rng(1)
    col = _regressors(rng, 20, 1)[:, 0]
    with pytest.raises(IdentificationError, match="collinear"):
        complex_least_squares(np.column_stack([col, 2.0 * col]), col)


def test_zero_regressor_is_refused() -> None:
    x = np.column_stack([np.ones(10, complex), np.zeros(10, complex)])
    with pytest.raises(IdentificationError, match="zero"):
        complex_least_squares(x, np.ones(10, complex))


def test_too_few_observations_refused() -> None:
    with pytest.raises(IdentificationError):
        complex_least_squares(np.ones((1, 3), complex), np.ones(1, complex))


def test_bias_compensation_removes_the_errors_in_variables_attenuation() -> None:
    rng = np.random.default_rng(21)
    m = 4000
    x_true = _regressors(rng, m, 2)
    theta = np.array([2.0, -1.0])
    z = x_true @ theta + _circular(rng, (m,), 0.1)
    noise_power = np.array([0.5, 0.0])  # E|n|^2 per bin of each regressor
    x_meas = x_true.copy()
    x_meas[:, 0] += _circular(rng, (m,), float(np.sqrt(noise_power[0])))
    plain = complex_least_squares(x_meas, z)
    corrected = bias_compensated_least_squares(x_meas, z, m * np.diag(noise_power), np.zeros(2))
    # plain LS shrinks theta_0 by 2 / (2 + 0.5) = 0.8; the corrected estimate does not
    assert plain.theta[0] == pytest.approx(2.0 * 2.0 / 2.5, rel=0.03)
    assert corrected.theta[0] == pytest.approx(2.0, rel=0.03)
    assert abs(corrected.theta[0] - 2.0) < 3.0 * np.sqrt(corrected.cov[0, 0])
