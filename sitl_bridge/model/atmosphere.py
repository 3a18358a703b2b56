"""International Standard Atmosphere, troposphere (0–11 km)."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Atmosphere", "isa", "isa_density", "G0"]

G0 = 9.80665  # standard gravity [m/s²]
_T0 = 288.15  # sea-level temperature [K]
_P0 = 101325.0  # sea-level pressure [Pa]
_LAPSE = 0.0065  # temperature lapse rate [K/m]
_R = 287.05287  # specific gas constant of air [J/(kg K)]
_GAMMA = 1.4
_EXP = G0 / (_LAPSE * _R)  # 5.2559


@dataclass(frozen=True)
class Atmosphere:
    """ISA state at one altitude: density [kg/m³], pressure [Pa], temperature [K], a [m/s]."""

    density_kg_m3: float
    pressure_pa: float
    temperature_k: float
    speed_of_sound_m_s: float


def isa(altitude_m: float) -> Atmosphere:
    """ISA troposphere at a geopotential altitude [m] (clamped to 0–11 km)."""
    h = min(max(altitude_m, 0.0), 11000.0)
    t = _T0 - _LAPSE * h
    p = _P0 * (t / _T0) ** _EXP
    return Atmosphere(p / (_R * t), p, t, math.sqrt(_GAMMA * _R * t))


def isa_density(altitude_m: float) -> float:
    """ISA density [kg/m³] (the hot-loop form of :func:`isa`)."""
    h = min(max(altitude_m, 0.0), 11000.0)
    rho: float = (_P0 / (_R * _T0)) * (1.0 - _LAPSE * h / _T0) ** (_EXP - 1.0)
    return rho
