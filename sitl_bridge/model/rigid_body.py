"""Flat-earth 6-DOF rigid-body equations of motion in body axes (x forward, z down).

State ``[u, v, w, p, q, r, phi, theta, psi, north, east, h]`` (h = altitude, up). Euler-angle
kinematics (no attitude near ±90° pitch is flown). Inertia tensor
``[[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]]`` with ``Ixz = ∫xz dm``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sitl_bridge.model.atmosphere import G0

__all__ = ["MassProperties", "rigid_body_derivatives"]


@dataclass(frozen=True)
class MassProperties:
    """Mass [kg] and body-axis inertias [kg m²] (``ixz = ∫xz dm``), with the Stevens–Lewis
    constants precomputed for the rotational equations."""

    mass_kg: float
    ixx: float
    iyy: float
    izz: float
    ixz: float

    @property
    def inertia_constants(self) -> tuple[float, ...]:
        """(c1 … c9) of the body-rate equations."""
        ixx, iyy, izz, ixz = self.ixx, self.iyy, self.izz, self.ixz
        gam = ixx * izz - ixz * ixz
        return (((iyy - izz) * izz - ixz * ixz) / gam, (ixx - iyy + izz) * ixz / gam,
                izz / gam, ixz / gam, (izz - ixx) / iyy, ixz / iyy, 1.0 / iyy,
                (ixx * (ixx - iyy) + ixz * ixz) / gam, ixx / gam)


def rigid_body_derivatives(x: Sequence[float], force: tuple[float, float, float],
                           moment: tuple[float, float, float], mass_kg: float,
                           c: Sequence[float]) -> list[float]:
    """Derivative of the 12-element state for body forces [N] and moments [N m] about the CG.

    ``c`` are the inertia constants of :attr:`MassProperties.inertia_constants`.
    """
    u, v, w, p, q, r, phi, theta, psi = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    fx, fy, fz = force
    ml, mm, mn = moment
    inv_m = 1.0 / mass_kg
    du = r * v - q * w + fx * inv_m - G0 * sth
    dv = p * w - r * u + fy * inv_m + G0 * sphi * cth
    dw = q * u - p * v + fz * inv_m + G0 * cphi * cth
    dp = (c[0] * r + c[1] * p) * q + c[2] * ml + c[3] * mn
    dq = c[4] * p * r - c[5] * (p * p - r * r) + c[6] * mm
    dr = (c[7] * p - c[1] * r) * q + c[3] * ml + c[8] * mn
    qs_rc = q * sphi + r * cphi
    dphi = p + sth / cth * qs_rc
    dtheta = q * cphi - r * sphi
    dpsi = qs_rc / cth
    dn = (u * cth * cpsi + v * (sphi * sth * cpsi - cphi * spsi)
          + w * (cphi * sth * cpsi + sphi * spsi))
    de = (u * cth * spsi + v * (sphi * sth * spsi + cphi * cpsi)
          + w * (cphi * sth * spsi - sphi * cpsi))
    dh = u * sth - v * sphi * cth - w * cphi * cth
    return [du, dv, dw, dp, dq, dr, dphi, dtheta, dpsi, dn, de, dh]
