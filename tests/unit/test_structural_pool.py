"""The structural pool (issue 14): earlier maneuvers moved to the latest gains by the delayed
loop's predicted change, weighed by how well that change is known."""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.placement import FeedbackTerm, LinearModel, predict_loop
from groundtune.core.structural_pool import (
    pool_structural,
    structural_changes,
    structural_jacobian,
)
from groundtune.core.tuner_types import MetricEstimate
from groundtune.errors import IdentificationError

TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
# A short-period closed loop flown at k0 (the paper case's size: zeta ~0.7, omega_n ~5).
K0 = (-0.12, 0.06)
MODEL = LinearModel(np.array([[-8.0, 1.1], [-24.0, -0.9]]), np.array([0.2, -67.0]))
NAMES = ("zeta", "omega_n_rad_s")


def _est(zeta: float, wn: float, sd: tuple[float, float] = (0.004, 0.03)) -> MetricEstimate:
    return MetricEstimate(NAMES, np.array([zeta, wn]), np.diag(np.square(sd)))


def test_without_delay_the_change_is_the_delay_free_loop_prediction() -> None:
    other = (-0.08, 0.05)
    d = structural_changes(MODEL, TERMS, K0, [other], 0.0)[0]
    at_k0 = predict_loop(MODEL, TERMS, K0, K0).metrics
    at_other = predict_loop(MODEL, TERMS, K0, other).metrics
    np.testing.assert_allclose(d, at_k0 - at_other, rtol=1e-6, atol=1e-9)


def test_the_delay_changes_the_predicted_change() -> None:
    other = (-0.08, 0.05)
    free = structural_changes(MODEL, TERMS, K0, [other], 0.0)[0]
    delayed = structural_changes(MODEL, TERMS, K0, [other], 0.05)[0]
    assert np.max(np.abs(delayed - free) / np.abs(free)) > 0.02


def test_jacobian_matches_the_changes_for_a_small_step() -> None:
    jac = structural_jacobian(MODEL, TERMS, K0, 0.05)
    step = np.array([1e-4, -2e-5])
    d = structural_changes(MODEL, TERMS, K0, [np.asarray(K0) - step], 0.05)[0]
    np.testing.assert_allclose(d, jac @ step, rtol=1e-3)


def test_an_exact_move_pools_two_maneuvers_into_two_maneuvers_worth() -> None:
    """A tiny width: the moved estimate counts fully, the band shrinks by sqrt(2)."""
    latest, other = _est(0.70, 5.0), _est(0.74, 4.8)
    change = np.array([[-0.04, 0.2]])
    pool = pool_structural(latest, [other], change, 1e-9, K0)
    np.testing.assert_allclose(pool.metrics.values, [0.70, 5.0], atol=1e-9)
    np.testing.assert_allclose(pool.metrics.sigma, latest.sigma / np.sqrt(2.0), rtol=1e-6)
    assert pool.support == pytest.approx(2.0, abs=1e-6)
    assert pool.consistency == pytest.approx(0.0, abs=1e-9)


def test_a_far_maneuver_adds_nothing() -> None:
    """A change 50 % of the metric with a 20 % width: the moved estimate weighs nothing."""
    latest, far = _est(0.70, 5.0), _est(1.05, 7.5)
    pool = pool_structural(latest, [far], np.array([[-0.35, -2.5]]), 0.2, K0)
    assert pool.support < 1.01
    np.testing.assert_allclose(pool.metrics.sigma, latest.sigma, rtol=0.01)


def test_the_width_sets_how_much_survives_the_move() -> None:
    latest, other = _est(0.70, 5.0), _est(0.72, 4.9)
    change = np.array([[-0.02, 0.1]])
    supports = [pool_structural(latest, [other], change, w, K0).support
                for w in (0.05, 0.2, 0.8)]
    assert supports[0] > supports[1] > supports[2] > 1.0


def test_a_moved_estimate_that_disagrees_is_flagged() -> None:
    """The structure says the metrics fall by 0.02 / 0.1, the data say they did not."""
    latest, other = _est(0.70, 5.0), _est(0.70, 5.0)
    pool = pool_structural(latest, [other], np.array([[-0.02, -0.1]]), 0.05, K0)
    assert pool.consistency > 9.21


def test_width_must_be_positive() -> None:
    with pytest.raises(IdentificationError, match="width"):
        pool_structural(_est(0.7, 5.0), [], np.zeros((0, 2)), 0.0, K0)


def test_estimates_scattering_beyond_their_covariances_widen_the_pool() -> None:
    """Reported sigma 0.1 % (as an identifier's sensor-noise covariance on a decimated
    link), the two estimates 2 % apart after the move: the variance factor grows the pool's
    band to the scatter; consistent estimates keep s^2 = 1."""
    tight = (0.0007, 0.005)
    latest, other = _est(0.70, 5.0, tight), _est(0.714, 5.1, tight)
    change = np.array([[0.0, 0.0]])
    trusted = pool_structural(latest, [other], change, 0.2, K0)
    scaled = pool_structural(latest, [other], change, 0.2, K0, scale_prior_dof=4.0)
    assert trusted.scale == 1.0 and scaled.scale > 10.0
    assert np.all(scaled.metrics.sigma > 3.0 * trusted.metrics.sigma)
    assert scaled.consistency < trusted.consistency
    agree = pool_structural(latest, [_est(0.70, 5.0, tight)], change, 0.2, K0,
                            scale_prior_dof=4.0)
    assert agree.scale == 1.0
