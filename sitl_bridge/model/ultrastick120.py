"""The NASA FASER Ultra Stick 120 airframe: geometry, mass, tables, calibration (a Plant).

Numbers from the project notes (aircraft-ultrastick120.md §1, §6): UMN geometry and inertias,
the Grauer paper's weight (16.4 lbf), Ixz = ∫xz dm = −0.19 kg m² (UMN sign). Aerodynamic forces
and moments act about the CG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sitl_bridge.model.aerodynamics import AeroModel
from sitl_bridge.model.atmosphere import G0, isa_density
from sitl_bridge.model.plant import INPUT_NAMES, NO_GUST, STATE_NAMES, AirframeOutputs, TrimResult
from sitl_bridge.model.propulsion import Propulsion
from sitl_bridge.model.rigid_body import MassProperties, rigid_body_derivatives
from sitl_bridge.model.trim import trim_level

__all__ = ["Geometry", "UltraStick120", "ULTRASTICK_MASS", "ULTRASTICK_GEOMETRY"]


@dataclass(frozen=True)
class Geometry:
    """Reference wing area [m²], span [m] and mean aerodynamic chord [m]."""

    area_m2: float
    span_m: float
    chord_m: float


ULTRASTICK_GEOMETRY = Geometry(area_m2=0.769237171, span_m=1.917192, chord_m=0.433578)
ULTRASTICK_MASS = MassProperties(mass_kg=7.439, ixx=0.8568, iyy=1.0095, izz=1.7005, ixz=-0.190)


class UltraStick120:
    """Nonlinear 6-DOF Ultra Stick 120 implementing :class:`sitl_bridge.model.plant.Plant`.

    Parameters
    ----------
    aero : the table aerodynamics (:class:`AeroModel`, with its calibration and the advance
        ratio J at which the power tables are read); :func:`sitl_bridge.aero_data.default_aero`
        reads the project's tables.
    """

    state_names = STATE_NAMES
    input_names = INPUT_NAMES

    def __init__(self, aero: AeroModel,
                 mass: MassProperties = ULTRASTICK_MASS,
                 geometry: Geometry = ULTRASTICK_GEOMETRY,
                 propulsion: Propulsion | None = None) -> None:
        self.aero = aero
        self.mass = mass
        self.geometry = geometry
        self.propulsion = propulsion if propulsion is not None else Propulsion()
        self._c = mass.inertia_constants

    def forces(self, x: Sequence[float], u: Sequence[float], gust: Sequence[float]
               ) -> tuple[tuple[float, float, float], tuple[float, float, float],
                          tuple[float, float, float]]:
        """Body forces [N], moments [N m] and air data (V [m/s], α, β [rad])."""
        g = self.geometry
        ua, va, wa = x[0] - gust[0], x[1] - gust[1], x[2] - gust[2]
        speed = math.sqrt(ua * ua + va * va + wa * wa)
        alpha = math.atan2(wa, ua)
        beta = math.asin(va / speed)
        half_v = 0.5 / speed
        cd, cy, cl, cll, cm, cn = self.aero.coefficients(
            alpha, beta, (x[3] - gust[3]) * g.span_m * half_v,
            (x[4] - gust[4]) * g.chord_m * half_v, (x[5] - gust[5]) * g.span_m * half_v,
            u[0], u[1], u[2])
        qs = 0.5 * isa_density(x[11]) * speed * speed * g.area_m2
        ca, sa = math.cos(alpha), math.sin(alpha)
        fx = qs * (cl * sa - cd * ca) + self.propulsion.thrust(u[3])
        fz = -qs * (cd * sa + cl * ca)
        qsb = qs * g.span_m
        moment = (qsb * (cll * ca - cn * sa), qs * g.chord_m * cm, qsb * (cll * sa + cn * ca))
        return (fx, qs * cy, fz), moment, (speed, alpha, beta)

    def derivatives(self, x: Sequence[float], u: Sequence[float],
                    gust: Sequence[float] = NO_GUST) -> list[float]:
        """State derivative (see :mod:`sitl_bridge.model.rigid_body` for the state)."""
        force, moment, _ = self.forces(x, u, gust)
        return rigid_body_derivatives(x, force, moment, self.mass.mass_kg, self._c)

    def outputs(self, x: Sequence[float], u: Sequence[float],
                gust: Sequence[float] = NO_GUST) -> AirframeOutputs:
        """True air data, rates, specific forces [g] (body axes, at the CG) and attitude."""
        force, _, (speed, alpha, beta) = self.forces(x, u, gust)
        k = 1.0 / (self.mass.mass_kg * G0)
        return AirframeOutputs(alpha, beta, speed, x[3], x[4], x[5], force[0] * k,
                               force[1] * k, force[2] * k, x[6], x[7], x[8], x[11])

    def trim(self, airspeed_m_s: float, altitude_m: float) -> TrimResult:
        """Straight-and-level trim (β = 0, wings level, ailerons and rudder neutral)."""
        return trim_level(self, airspeed_m_s, altitude_m)
