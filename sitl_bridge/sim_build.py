"""The parts a :class:`sitl_bridge.sim.Simulation` is built from, for a :class:`SimConfig`.

The calibrated Ultra Stick 120 and its trim (both cached), the two outer loops that hold the
test condition (autothrottle, safety pilot; :mod:`sitl_bridge.fcs.outer`) and the Dryden
turbulence. :func:`default_plant` and :func:`default_trim` are importable from
:mod:`sitl_bridge.sim` too.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sitl_bridge.aero_data import default_aero
from sitl_bridge.config import SimConfig
from sitl_bridge.fcs.outer import Autothrottle, AutothrottleSpec, SafetyPilot, SafetyPilotSpec
from sitl_bridge.fcs.turbulence import DrydenTurbulence
from sitl_bridge.model.plant import Plant, TrimResult
from sitl_bridge.model.ultrastick120 import UltraStick120

__all__ = ["default_plant", "default_trim", "make_outer_loops", "make_turbulence"]


@lru_cache(maxsize=8)
def default_plant(advance_ratio: float = 0.7) -> UltraStick120:
    """The calibrated Ultra Stick 120 (cached: building the tables takes a few ms)."""
    return UltraStick120(default_aero(advance_ratio=advance_ratio))


@lru_cache(maxsize=64)
def default_trim(airspeed_m_s: float, altitude_m: float, advance_ratio: float = 0.7) -> TrimResult:
    """Trim of :func:`default_plant` (cached)."""
    return default_plant(advance_ratio).trim(airspeed_m_s, altitude_m)


def make_outer_loops(cfg: SimConfig, trim: TrimResult
                     ) -> tuple[Autothrottle | None, SafetyPilot | None]:
    """The autothrottle and the safety pilot at ``trim`` (None where ``cfg`` turns one off)."""
    dt = 1.0 / cfg.fcs_rate_hz
    at = (Autothrottle(AutothrottleSpec(cfg.autothrottle_kp, cfg.autothrottle_ki,
                                        lag_tau_s=cfg.throttle_lag_s,
                                        energy_weight=cfg.autothrottle_energy_weight),
                       trim.airspeed_m_s, trim.altitude_m, trim.throttle, dt)
          if cfg.autothrottle else None)
    hold = (SafetyPilot(SafetyPilotSpec(cfg.safety_pilot_k_theta, cfg.safety_pilot_k_h,
                                        lag_tau_s=cfg.safety_pilot_lag_s,
                                        release_s=cfg.safety_pilot_release_s,
                                        k_v=cfg.safety_pilot_k_v,
                                        fade_tau_s=cfg.safety_pilot_fade_s),
                        trim.state[7], trim.altitude_m, dt, trim.airspeed_m_s)
            if cfg.safety_pilot else None)
    return at, hold


def make_turbulence(cfg: SimConfig, plant: Plant,
                    rng: np.random.Generator) -> DrydenTurbulence | None:
    """Dryden turbulence on the integration grid, drawn from ``rng`` (None in still air)."""
    if cfg.turbulence_w20_m_s <= 0.0:
        return None
    span = float(getattr(getattr(plant, "geometry", None), "span_m", 1.9))
    return DrydenTurbulence(cfg.turbulence_w20_m_s, cfg.altitude_m, cfg.airspeed_m_s, span,
                            1.0 / cfg.integration_rate_hz, rng)
