"""Pole placement with the identified delay in the feedback path, anchored at the flown gains.

:func:`groundtune.core.placement.place_gains` predicts the loop at new gains as
``A(k0) + b (F(k) - F(k0))``: the feedback change reaches the airframe at once. In the
aircraft it passes the same delay and actuator as the stick, so on the SITL's paper case the
delay-free prediction from maneuver 2 ([-0.053, +0.050]) overshoots k_alpha by ~6 % (mean
-0.138 against -0.1305 where the identifier reads the targets, 100 seeds), and a maneuver is
spent coming back.

Here the loop at new gains is :func:`groundtune.core.margins.loop_margins`' closed loop with the
identified equivalent delay (a Pade approximant) and the actuator lag, and its short-period
pair (the two slowest poles, ``[-(p1 + p2), p1 p2] = [2 zeta omega_n, omega_n^2]``) gives
gamma = (zeta, omega_n). That loop re-applies the flown gains through the delay, so it does not
reproduce the identified model at ``k0`` exactly; the prediction is anchored there, in the
metrics the targets are set in:

    gamma_pred(k) = gamma_identified(k0) + gamma_delayed(k) - gamma_delayed(k0),

and the gains solve ``gamma_pred(k) = gamma_d`` by Gauss-Newton (least squares when there are
more or fewer gains than metrics), from the delay-free solution.
On the same 100 seeds it gives [-0.1308, +0.0603] from maneuver 2 (sd 0.007 / 0.002) and
[-0.103, +0.056] from the open loop (delay-free: [-0.065, +0.060]; the truth's target gains
are [-0.1254, +0.0600]).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from groundtune.core.gauss_newton import GaussNewtonSettings, gauss_newton
from groundtune.core.margins import loop_margins
from groundtune.core.metrics import zeta_omega_n_of_denominator as _zeta_omega
from groundtune.core.placement import FeedbackTerm, LinearModel, place_gains
from groundtune.errors import IdentificationError

__all__ = ["place_gains_delayed", "delayed_coefficients", "delayed_metrics"]

FloatArray = NDArray[np.float64]

#: 25 steps, forward differences of 1e-6 relative (gains under 1 as 1), stopping at a step
#: under 1e-9 relative; the two residuals must vanish to 1e-6
_SOLVER = GaussNewtonSettings(iterations=25, rel_step=1e-6, floor=1.0, tol=1e-9,
                              residual_tol=1e-6, what="delayed pole placement")


def delayed_coefficients(model: LinearModel, terms: Sequence[FeedbackTerm],
                         gains_flown: Sequence[float] | FloatArray,
                         gains: Sequence[float] | FloatArray, delay_s: float,
                         actuator_tau_s: float = 0.0) -> FloatArray:
    """``[2 zeta omega_n, omega_n^2]`` of the two slowest poles of the delayed loop at
    ``gains`` (real: the sum and product of a conjugate pair or of two real poles)."""
    poles = loop_margins(model, terms, gains_flown, gains, delay_s=delay_s,
                         actuator_tau_s=actuator_tau_s, points=2).poles
    slow = poles[np.argsort(np.abs(poles))[:2]]
    return np.array([-float(np.real(np.sum(slow))), float(np.real(np.prod(slow)))])


def delayed_metrics(model: LinearModel, terms: Sequence[FeedbackTerm],
                    gains_flown: Sequence[float] | FloatArray, gains: Sequence[float] | FloatArray,
                    delay_s: float, actuator_tau_s: float = 0.0) -> FloatArray:
    """``[zeta, omega_n]`` of the two slowest poles of the delayed loop at ``gains`` (not
    anchored: differences of it between two gain sets are the structural prediction of how
    the metrics move).

    Raises
    ------
    IdentificationError
        If the slow pair has ``omega_n^2 <= 0``.
    """
    return _zeta_omega(delayed_coefficients(model, terms, gains_flown, gains, delay_s,
                                            actuator_tau_s))


def place_gains_delayed(model: LinearModel, terms: Sequence[FeedbackTerm],
                        gains_flown: Sequence[float], zeta: float, omega_n: float,
                        delay_s: float, actuator_tau_s: float = 0.0,
                        anchor: tuple[float, float] | None = None) -> FloatArray:
    """Gains whose delayed loop, anchored at the identified model, has ``zeta``, ``omega_n``.

    ``anchor``: (zeta, omega_n) at ``gains_flown`` to anchor at instead of the model's own
    metrics (e.g. an estimate pooled over several maneuvers there).

    Raises
    ------
    IdentificationError
        If the model is not 2x2, the gains do not move the poles, or Gauss-Newton
        (:func:`groundtune.core.gauss_newton.gauss_newton`) does not converge (the caller may
        fall back to the delay-free placement).
    """
    k0 = np.asarray(gains_flown, dtype=np.float64)
    a = np.asarray(model.a_matrix, dtype=np.float64)
    if a.shape != (2, 2):
        raise IdentificationError(f"pole placement needs a 2x2 model, got {a.shape}")
    goal = np.array([zeta, omega_n])
    own = _zeta_omega(np.array([-float(np.trace(a)), float(np.linalg.det(a))]))
    at = own if anchor is None else np.asarray(anchor, dtype=np.float64)

    def residual(k: FloatArray) -> FloatArray:
        c = delayed_coefficients(model, terms, k0, k, delay_s, actuator_tau_s)
        return np.asarray((_zeta_omega(c) - at_k0 + at - goal) / goal, dtype=np.float64)

    at_k0 = _zeta_omega(delayed_coefficients(model, terms, k0, k0, delay_s, actuator_tau_s))
    k = np.asarray(place_gains(model, terms, gains_flown, zeta, omega_n), dtype=np.float64)
    return gauss_newton(lambda g, _: (residual(g), None), k, None, _SOLVER).x
