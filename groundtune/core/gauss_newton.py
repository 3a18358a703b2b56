"""Forward-difference Gauss-Newton on a residual of the gains: the placements' shared solver.

:func:`groundtune.core.delayed_placement.place_gains_delayed` and
:func:`groundtune.core.measured_reclose.place_gains_measured` both solve ``r(k) = 0`` (least
squares when there are more or fewer gains than residuals) for the gains ``k`` of a smooth,
noise-free prediction, with the same loop:

- the Jacobian by forward differences, column ``i`` with the step
  ``h_i = rel_step * max(floor, |k_i|)``: ``(r(k + h_i e_i) - r(k)) / h_i``;
- a Jacobian of rank 0 is refused (the gains do not move the residual);
- the undamped, unclipped step ``dk = lstsq(J, -r)``, at most ``iterations`` times, stopping
  after a step with ``max |dk| < tol * max(floor, max |k|)``;
- the solution is refused when it is not finite or, with at least as many gains as
  residuals, when ``max |r| > residual_tol`` (the residual must vanish there).

The residual may carry a state from one evaluation to the next (the measured placement's ES
match is warm-started from the match at the current gains): ``residual(k, state)`` returns
``(r, new_state)``; the Jacobian's columns are evaluated from the current gains' state and
their new states dropped, so that the state follows the iterates only.

:func:`central_jacobian` is the central-difference Jacobian of a smooth map with the same
step rule (``h_j = rel_step * max(floor, |x_j|)``): the structural mode's
(:func:`groundtune.core.structural_pool.structural_jacobian`) and the joint fit's metric
gradients (:func:`groundtune.core.joint.metric_jacobian`).

Not the tuner's Gauss-Newton update (:func:`groundtune.core.tuner_steps.gauss_newton`, the
paper's one limited step on measured sensitivities) nor the joint fit's Levenberg-Marquardt
(:func:`groundtune.core.joint.levenberg_marquardt`, damped and clipped to the bounds).

Pure numerics: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import IdentificationError

__all__ = ["GaussNewtonSettings", "GaussNewtonResult", "gauss_newton", "central_jacobian"]

FloatArray = NDArray[np.float64]
State = TypeVar("State")


@dataclass(frozen=True)
class GaussNewtonSettings:
    """The loop's numbers (module doc).

    Attributes
    ----------
    iterations : the most Gauss-Newton steps.
    rel_step : the forward difference's relative step.
    floor : the scale under which a gain counts as this size (the difference step and the
        stopping rule).
    tol : the stopping rule's relative step size.
    residual_tol : the largest ``|r|`` accepted when there are at least as many gains as
        residuals.
    what : names the problem in the refusals' messages (e.g. ``"delayed pole placement"``).
    """

    iterations: int
    rel_step: float
    floor: float
    tol: float
    residual_tol: float
    what: str = "Gauss-Newton"


@dataclass(frozen=True)
class GaussNewtonResult(Generic[State]):
    """The solution: ``x`` the gains, ``residual`` r there, ``state`` the residual's state
    there, ``iterations`` the steps taken."""

    x: FloatArray
    residual: FloatArray
    state: State
    iterations: int


def gauss_newton(residual: Callable[[FloatArray, State], tuple[FloatArray, State]],
                 x0: Sequence[float] | FloatArray, state0: State,
                 settings: GaussNewtonSettings) -> GaussNewtonResult[State]:
    """Solve ``residual(x, state)[0] = 0`` from ``x0`` (least squares when not square; module
    doc); ``state0`` is the state the first evaluation starts from.

    Raises
    ------
    IdentificationError
        The Jacobian has rank 0 (the residual does not move with x), or the solution is not
        finite or, with ``x.size >= r.size``, its residual exceeds ``settings.residual_tol``.
    """
    x = np.asarray(x0, dtype=np.float64).copy()
    r, state = residual(x, state0)
    done = 0
    for _ in range(settings.iterations):
        done += 1
        jac = np.empty((r.size, x.size))
        for i in range(x.size):
            h = settings.rel_step * max(settings.floor, abs(float(x[i])))
            e = np.zeros_like(x)
            e[i] = h
            jac[:, i] = (residual(x + e, state)[0] - r) / h
        if np.linalg.matrix_rank(jac) == 0:
            raise IdentificationError(f"{settings.what}: the residual does not move with the "
                                      "gains (Jacobian of rank 0)")
        step, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        x = x + step
        r, state = residual(x, state)
        if float(np.max(np.abs(step))) < settings.tol * max(settings.floor,
                                                            float(np.max(np.abs(x)))):
            break
    exact = x.size >= r.size  # as many unknowns as residuals: the residual must vanish
    if not np.all(np.isfinite(x)) or (exact and float(np.max(np.abs(r))) > settings.residual_tol):
        raise IdentificationError(
            f"{settings.what} did not converge (residual {np.max(np.abs(r)):.3g})")
    return GaussNewtonResult(x=x, residual=np.asarray(r, dtype=np.float64), state=state,
                             iterations=done)


def central_jacobian(func: Callable[[FloatArray], FloatArray], x: Sequence[float] | FloatArray,
                     rel_step: float = 1e-6, floor: float = 1.0) -> FloatArray:
    """(m, n) ``d func / d x`` at ``x`` by central differences, column ``j`` with the step
    ``h_j = rel_step * max(floor, |x_j|)``: ``(func(x + h_j e_j) - func(x - h_j e_j)) / (2 h_j)``
    (``func`` maps (n,) to (m,))."""
    x0 = np.asarray(x, dtype=np.float64)
    columns = []
    for j in range(x0.size):
        h = rel_step * max(floor, abs(float(x0[j])))
        e = np.zeros_like(x0)
        e[j] = h
        columns.append((np.asarray(func(x0 + e), dtype=np.float64)
                        - np.asarray(func(x0 - e), dtype=np.float64)) / (2.0 * h))
    return np.asarray(np.column_stack(columns), dtype=np.float64)
