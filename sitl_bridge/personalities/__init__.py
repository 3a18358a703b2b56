"""Autopilot personalities of the surrogate SITL: the paper's SAS, ArduPlane-style, PX4-style.

A scenario selects one with ``SimConfig.autopilot`` ("sas", the default, "arduplane", "px4");
:func:`get_personality` gives its description (parameter table, protocol policy, modes) and
:func:`make_autopilot` the in-simulation pitch loop (None for the SAS, which
:class:`sitl_bridge.sim.Simulation` runs itself).
"""

from __future__ import annotations

from collections.abc import Mapping

from groundtune.errors import ScenarioError
from sitl_bridge.config import AUTOPILOTS
from sitl_bridge.params import PARAM_TABLE
from sitl_bridge.personalities.arduplane import ARDUPLANE, ArduPlanePitch
from sitl_bridge.personalities.common import Personality, PitchAutopilot
from sitl_bridge.personalities.px4 import PX4, Px4Pitch

__all__ = ["Personality", "PitchAutopilot", "SAS", "ARDUPLANE", "PX4", "PERSONALITIES",
           "get_personality", "make_autopilot"]

SAS = Personality("sas", PARAM_TABLE, "sitl", {"SAS": 0}, ("SAS",), "SAS")

PERSONALITIES: dict[str, Personality] = {"sas": SAS, "arduplane": ARDUPLANE, "px4": PX4}
assert tuple(PERSONALITIES) == AUTOPILOTS


def get_personality(name: str) -> Personality:
    """The personality called ``name`` (ScenarioError naming the valid ones otherwise)."""
    try:
        return PERSONALITIES[name]
    except KeyError:
        raise ScenarioError(f"unknown autopilot {name!r}; valid: "
                            f"{', '.join(PERSONALITIES)}") from None


def make_autopilot(name: str, delta_trim_rad: float, dt_s: float,
                   values: Mapping[str, float] | None = None,
                   mode: str | None = None) -> PitchAutopilot | None:
    """The in-simulation pitch loop of personality ``name`` (None for "sas")."""
    get_personality(name)
    vals = dict(values or {})
    if name == "arduplane":
        return ArduPlanePitch(delta_trim_rad, dt_s, vals, mode or None)
    if name == "px4":
        return Px4Pitch(delta_trim_rad, dt_s, vals, mode or None)
    return None
