"""Axis conversions between stability and body axes, and air-data angles."""

from __future__ import annotations

import math

__all__ = ["stability_to_body", "body_to_stability", "air_data"]


def stability_to_body(x_s: float, y_s: float, z_s: float,
                      alpha: float) -> tuple[float, float, float]:
    """Rotate a stability-axis vector into body axes (rotation by α about y) [same units]."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return x_s * ca - z_s * sa, y_s, x_s * sa + z_s * ca


def body_to_stability(x_b: float, y_b: float, z_b: float,
                      alpha: float) -> tuple[float, float, float]:
    """Rotate a body-axis vector into stability axes (inverse of :func:`stability_to_body`)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return x_b * ca + z_b * sa, y_b, -x_b * sa + z_b * ca


def air_data(u: float, v: float, w: float) -> tuple[float, float, float]:
    """Airspeed [m/s], α [rad], β [rad] from the air-relative body velocity [m/s]."""
    speed = math.sqrt(u * u + v * v + w * w)
    alpha = math.atan2(w, u)
    beta = math.asin(v / speed) if speed > 0.0 else 0.0
    return speed, alpha, beta
