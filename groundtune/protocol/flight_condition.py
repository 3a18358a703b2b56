"""The flight condition a maneuver must be flown at: airspeed, altitude, wings level.

:func:`check_condition` judges recent telemetry samples (arrays passed in, SI) against the
scenario's condition and tolerances: the mean airspeed and altitude within their tolerances of
the targets, the largest |roll| below the limit. Before a maneuver the last ``window_s`` of
telemetry is judged (the maneuver waits, up to a limit, for the condition); after it the whole
maneuver window is judged, and a drifted maneuver is flown again. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import ScenarioError

__all__ = ["FlightCondition", "ConditionVerdict", "check_condition"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FlightCondition:
    """Targets and tolerances (SI). A target of None is not checked."""

    airspeed_m_s: float | None
    altitude_m: float | None
    airspeed_tol_m_s: float = 2.0
    altitude_tol_m: float = 30.0
    max_roll_rad: float = math.radians(10.0)

    def __post_init__(self) -> None:
        if not (self.airspeed_tol_m_s > 0 and self.altitude_tol_m > 0 and self.max_roll_rad > 0):
            raise ScenarioError(f"flight-condition tolerances must be > 0, got {self!r}")


@dataclass(frozen=True)
class ConditionVerdict:
    """``ok`` and, when not, the reasons (each naming the measured value and the limit)."""

    ok: bool
    reasons: tuple[str, ...]


def _mean(x: FloatArray | None) -> float | None:
    if x is None or np.asarray(x).size == 0:
        return None
    return float(np.mean(x))


def check_condition(cond: FlightCondition, *, airspeed_m_s: FloatArray | None,
                    altitude_m: FloatArray | None, roll_rad: FloatArray | None) -> ConditionVerdict:
    """Judge samples against ``cond``; a checked quantity without samples is a reason too."""
    reasons: list[str] = []
    checks = ((cond.airspeed_m_s, cond.airspeed_tol_m_s, airspeed_m_s, "airspeed", "m/s"),
              (cond.altitude_m, cond.altitude_tol_m, altitude_m, "altitude", "m"))
    for target, tol, samples, what, unit in checks:
        if target is None:
            continue
        mean = _mean(samples)
        if mean is None:
            reasons.append(f"no {what} samples")
        elif abs(mean - target) > tol:
            reasons.append(f"{what} {mean:.1f} {unit} is more than {tol:g} {unit} from "
                           f"{target:g} {unit}")
    if roll_rad is None or np.asarray(roll_rad).size == 0:
        reasons.append("no roll samples")
    else:
        worst = float(np.max(np.abs(roll_rad)))
        if worst > cond.max_roll_rad:
            reasons.append(f"roll {math.degrees(worst):.1f} deg exceeds "
                           f"{math.degrees(cond.max_roll_rad):g} deg (wings not level)")
    return ConditionVerdict(not reasons, tuple(reasons))
