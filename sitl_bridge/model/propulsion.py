"""Simple propulsion: thrust proportional to throttle, along body x through the CG.

Adequate for the longitudinal SAS study (notes §3): the throttle is held at trim during the
maneuvers; T_max = 35 N gives the ≈ 11 N cruise thrust at throttle ≈ 0.3.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Propulsion"]


@dataclass(frozen=True)
class Propulsion:
    """Thrust ``T = throttle * max_thrust_n`` [N], throttle clamped to 0–1."""

    max_thrust_n: float = 35.0

    def thrust(self, throttle: float) -> float:
        """Thrust [N] for a throttle setting [0–1]."""
        t = 0.0 if throttle < 0.0 else (1.0 if throttle > 1.0 else throttle)
        return t * self.max_thrust_n
