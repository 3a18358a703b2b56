"""The placements' shared forward-difference Gauss-Newton and the central-difference Jacobian
(groundtune.core.gauss_newton)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundtune.core.gauss_newton import GaussNewtonSettings, central_jacobian, gauss_newton
from groundtune.errors import IdentificationError

# the delayed placement's numbers
SETTINGS = GaussNewtonSettings(iterations=25, rel_step=1e-6, floor=1.0, tol=1e-9,
                               residual_tol=1e-6, what="test problem")


def _circle_hyperbola(x: np.ndarray, state: None) -> tuple[np.ndarray, None]:
    """x0^2 + x1^2 = 4 and x0 x1 = 1: the root with x0 > x1 > 0 is
    ((sqrt 6 + sqrt 2) / 2, (sqrt 6 - sqrt 2) / 2)."""
    return np.array([x[0] ** 2 + x[1] ** 2 - 4.0, x[0] * x[1] - 1.0]), state


def test_it_solves_a_nonlinear_two_by_two_system_to_1e_10() -> None:
    truth = np.array([(math.sqrt(6.0) + math.sqrt(2.0)) / 2.0,
                      (math.sqrt(6.0) - math.sqrt(2.0)) / 2.0])
    out = gauss_newton(_circle_hyperbola, [2.5, 0.2], None, SETTINGS)
    assert np.max(np.abs(out.x - truth)) < 1e-10
    assert np.max(np.abs(out.residual)) < 1e-10
    assert 1 < out.iterations < SETTINGS.iterations  # it stopped on the step rule


def test_the_stopping_rule_ends_it_early_when_the_tolerance_is_loose() -> None:
    loose = GaussNewtonSettings(iterations=25, rel_step=1e-6, floor=1.0, tol=1e-1,
                                residual_tol=1.0)
    tight = gauss_newton(_circle_hyperbola, [2.5, 0.2], None, SETTINGS)
    early = gauss_newton(_circle_hyperbola, [2.5, 0.2], None, loose)
    assert early.iterations < tight.iterations


def test_more_residuals_than_gains_is_least_squares() -> None:
    # r = [x - 1, 2 (x - 3)]: the least-squares x is (1 + 4 * 3) / 5 = 2.6, r does not vanish
    out = gauss_newton(lambda x, s: (np.array([x[0] - 1.0, 2.0 * (x[0] - 3.0)]), s), [0.0],
                       None, SETTINGS)
    assert out.x[0] == pytest.approx(2.6, abs=1e-9)
    assert np.max(np.abs(out.residual)) > 0.1


def test_the_state_follows_the_iterates_not_the_differences() -> None:
    seen: list[int] = []

    def residual(x: np.ndarray, state: int) -> tuple[np.ndarray, int]:
        seen.append(state)
        r, _ = _circle_hyperbola(x, None)
        return r, state + 1

    out = gauss_newton(residual, [2.5, 0.2], 0, SETTINGS)
    # per iteration: two difference columns from the iterate's state, then the new iterate
    assert out.state == out.iterations + 1
    assert seen == [0] + [s for k in range(1, out.iterations + 1) for s in (k, k, k)]


def test_a_residual_the_gains_do_not_move_is_refused() -> None:
    with pytest.raises(IdentificationError, match="does not move"):
        gauss_newton(lambda x, s: (np.array([1.0, 2.0]), s), [0.1, 0.2], None, SETTINGS)


def test_a_system_without_a_root_is_refused() -> None:
    with pytest.raises(IdentificationError, match="test problem did not converge"):
        gauss_newton(lambda x, s: (np.array([x[0] ** 2 + 1.0, x[1] ** 2 + 1.0]), s),
                     [0.5, -0.5], None, SETTINGS)


def test_the_difference_step_is_relative_above_the_floor() -> None:
    # a residual whose forward difference depends on the step: r = x^2 - c; with rel_step
    # 1e-2 the Jacobian 2x + h is visibly off, so the iterates differ from an exact Newton's
    c = 9.0
    coarse = GaussNewtonSettings(iterations=1, rel_step=1e-2, floor=1.0, tol=0.0,
                                 residual_tol=math.inf)
    x0 = 10.0
    out = gauss_newton(lambda x, s: (np.array([x[0] ** 2 - c]), s), [x0], None, coarse)
    h = 1e-2 * max(1.0, x0)
    assert out.x[0] == pytest.approx(x0 - (x0**2 - c) / (2.0 * x0 + h), rel=1e-12)


def test_central_jacobian_of_a_known_map() -> None:
    def f(x: np.ndarray) -> np.ndarray:
        return np.array([math.sin(x[0]) * x[1], math.exp(x[1]), x[0] ** 3])

    x = np.array([0.7, -0.3])
    exact = np.array([[math.cos(0.7) * -0.3, math.sin(0.7)],
                      [0.0, math.exp(-0.3)],
                      [3.0 * 0.7**2, 0.0]])
    assert np.max(np.abs(central_jacobian(f, x) - exact)) < 1e-8
    # its error is second order in the step: a coarse step shows it
    assert np.max(np.abs(central_jacobian(f, x, rel_step=1e-1) - exact)) > 1e-4
