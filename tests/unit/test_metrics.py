"""Metrics gamma(theta) and the unscented transform, against closed forms and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.metrics import (
    FALLBACK_ALPHA,
    METRIC_SETS,
    estimate_metrics,
    metric_function,
    metric_names,
    unscented_transform,
    zeta_omega_n,
)
from groundtune.errors import IdentificationError

RTPID_THETA = np.array([-0.6, 0.95, -0.115, -4.3, -1.2, -5.157])  # SIDPAC rtpid_demo short period


def _theta_from_modal(zeta: float, wn: float) -> np.ndarray:
    """A = [[0, 1], [-wn^2, -2 zeta wn]] as theta (B arbitrary)."""
    return np.array([0.0, 1.0, 0.1, -wn * wn, -2.0 * zeta * wn, -3.0])


def test_zeta_wn_matches_reference_values() -> None:
    zeta, wn = zeta_omega_n(RTPID_THETA)
    assert zeta == pytest.approx(0.41058, abs=5e-5)
    assert wn == pytest.approx(2.19203, abs=5e-5)


@given(zeta=st.floats(0.05, 0.98), wn=st.floats(0.5, 20.0))
def test_zeta_wn_equals_the_eigenvalue_route_for_complex_poles(zeta: float, wn: float) -> None:
    theta = _theta_from_modal(zeta, wn)
    lam = np.linalg.eigvals(np.array([[theta[0], theta[1]], [theta[3], theta[4]]]))[0]
    expected = np.array([-lam.real / abs(lam), abs(lam)])
    np.testing.assert_allclose(zeta_omega_n(theta), expected, rtol=1e-9)


def test_zeta_wn_is_smooth_through_critical_damping() -> None:
    zetas = np.linspace(0.9, 1.1, 41)
    values = np.array([zeta_omega_n(_theta_from_modal(z, 3.0)) for z in zetas])
    np.testing.assert_allclose(values[:, 0], zetas, rtol=1e-12)
    np.testing.assert_allclose(values[:, 1], 3.0, rtol=1e-12)


def test_unstable_saddle_has_no_zeta_wn() -> None:
    with pytest.raises(IdentificationError, match="det A"):
        zeta_omega_n(np.array([1.0, 1.0, 0.0, 1.0, -1.0, 0.0]))


def test_pole_and_settling_sets_match_closed_forms() -> None:
    theta = _theta_from_modal(0.5, 2.0)
    real, imag = metric_function("pole")(theta)
    assert real == pytest.approx(-1.0) and imag == pytest.approx(np.sqrt(3.0))
    ts, overshoot = metric_function("settling_overshoot")(theta)
    assert ts == pytest.approx(4.0)
    assert overshoot == pytest.approx(np.exp(-np.pi * 0.5 / np.sqrt(0.75)))
    assert metric_function("settling_overshoot")(_theta_from_modal(1.3, 2.0))[1] == 0.0
    assert metric_names("pole") == ("pole_real_rad_s", "pole_imag_rad_s")


def test_unknown_metric_set_names_the_valid_ones() -> None:
    with pytest.raises(IdentificationError, match="zeta_wn"):
        metric_function("bandwidth")
    assert set(METRIC_SETS) == {"zeta_wn", "pole", "settling_overshoot", "attitude_es"}


@given(seed=st.integers(0, 10_000))
def test_unscented_transform_is_exact_on_linear_maps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    jac = rng.standard_normal((3, 6))
    offset = rng.standard_normal(3)
    mean = rng.standard_normal(6)
    root = rng.standard_normal((6, 6))
    cov = root @ root.T
    ut = unscented_transform(lambda x: jac @ x + offset, mean, cov)
    np.testing.assert_allclose(ut.mean, jac @ mean + offset, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ut.cov, jac @ cov @ jac.T, rtol=1e-9, atol=1e-9)


def test_unscented_transform_handles_zero_covariance() -> None:
    ut = unscented_transform(zeta_omega_n, RTPID_THETA, np.zeros((6, 6)))
    np.testing.assert_allclose(ut.mean, zeta_omega_n(RTPID_THETA))
    np.testing.assert_allclose(ut.cov, 0.0, atol=1e-30)


def _zeta_wn_vectorised(samples: np.ndarray) -> np.ndarray:
    tr = samples[:, 0] + samples[:, 4]
    det = samples[:, 0] * samples[:, 4] - samples[:, 1] * samples[:, 3]
    wn = np.sqrt(det)
    return np.column_stack([-tr / (2.0 * wn), wn])


def test_unscented_transform_agrees_with_20000_sample_monte_carlo() -> None:
    sigma = 0.05 * np.abs(RTPID_THETA)
    cov = np.diag(sigma**2)
    rng = np.random.default_rng(2024)
    samples = RTPID_THETA + rng.standard_normal((20_000, 6)) * sigma
    mc = _zeta_wn_vectorised(samples)
    est = estimate_metrics(RTPID_THETA, cov, "zeta_wn")
    sd_ut = np.sqrt(np.diag(est.cov))
    sd_mc = mc.std(axis=0, ddof=1)
    np.testing.assert_allclose(sd_ut, sd_mc, rtol=0.05)
    np.testing.assert_allclose(est.ut_mean, mc.mean(axis=0), rtol=0.01)
    np.testing.assert_allclose(est.values, zeta_omega_n(RTPID_THETA))


def test_sigma_points_outside_the_domain_fall_back_to_the_linearised_covariance() -> None:
    theta = _theta_from_modal(0.5, 1.0)  # det A = 1
    cov = np.diag([0.0, 0.0, 0.0, 0.25, 0.0, 0.0])  # sigma(M_alpha) = 0.5: +-sqrt(6) sigma crosses
    est = estimate_metrics(theta, cov, "zeta_wn")
    assert est.ut_alpha == FALLBACK_ALPHA
    # delta method: d omega_n / d M_alpha = -1 / (2 omega_n) = -0.5 -> sd 0.25
    assert np.sqrt(est.cov[1, 1]) == pytest.approx(0.25, rel=0.03)
    assert estimate_metrics(theta, cov / 100.0).ut_alpha == 1.0
