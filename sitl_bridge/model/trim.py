"""Straight-and-level trim of a :class:`~sitl_bridge.model.plant.Plant`.

Solves u̇ = ẇ = q̇ = 0 for (α, δe, throttle) with γ = 0 (θ = α), β = 0, wings level and
aileron/rudder neutral, at a given true airspeed and altitude.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from sitl_bridge.model.plant import TrimResult

if TYPE_CHECKING:
    from sitl_bridge.model.plant import Plant

__all__ = ["trim_level", "level_state", "TrimError"]


class TrimError(ArithmeticError):
    """No straight-and-level trim exists at the requested condition (e.g. beyond stall)."""


def level_state(airspeed_m_s: float, altitude_m: float, alpha_rad: float) -> list[float]:
    """Wings-level, straight-and-level state vector at α (θ = α, heading north)."""
    return [airspeed_m_s * math.cos(alpha_rad), 0.0, airspeed_m_s * math.sin(alpha_rad),
            0.0, 0.0, 0.0, 0.0, alpha_rad, 0.0, 0.0, 0.0, altitude_m]


def trim_level(plant: Plant, airspeed_m_s: float, altitude_m: float,
               tol: float = 1e-9) -> TrimResult:
    """Trim ``plant`` in straight-and-level flight; raises :class:`TrimError` if impossible."""

    def residual(z: NDArray[np.float64]) -> NDArray[np.float64]:
        x = level_state(airspeed_m_s, altitude_m, float(z[0]))
        d = plant.derivatives(x, [float(z[1]), 0.0, 0.0, float(z[2])])
        return np.array([d[0], d[2], d[4]])

    sol = least_squares(residual, np.array([0.04, -0.06, 0.3]), xtol=1e-14, ftol=1e-14,
                        gtol=1e-14, bounds=([-0.08, -0.45, 0.0], [0.7, 0.45, 1.0]))
    res = float(np.max(np.abs(residual(sol.x))))
    if res > 1e-6:
        raise TrimError(f"no level trim at V={airspeed_m_s!r} m/s, h={altitude_m!r} m "
                        f"(residual {res:.3g}; alpha={sol.x[0]:.4f} rad, "
                        f"elevator={sol.x[1]:.4f} rad, throttle={sol.x[2]:.3f})")
    alpha, de, thr = (float(v) for v in sol.x)
    x = level_state(airspeed_m_s, altitude_m, alpha)
    thrust = thr * float(getattr(getattr(plant, "propulsion", None), "max_thrust_n", math.nan))
    return TrimResult(airspeed_m_s, altitude_m, alpha, de, thr, thrust, tuple(x),
                      (de, 0.0, 0.0, thr), res)
