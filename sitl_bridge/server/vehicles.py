"""Which Vehicle class serves which autopilot personality (imported only when one is used).

The personalities' vehicles (:mod:`.vehicle_arduplane`, :mod:`.vehicle_px4`) build on
:mod:`.dialects`; this registry sits above them so that nothing imports back.
"""

from __future__ import annotations

from groundtune.errors import ScenarioError
from sitl_bridge.server.vehicle import Vehicle

__all__ = ["vehicle_class"]


def vehicle_class(autopilot: str) -> type[Vehicle]:
    """The Vehicle class serving personality ``autopilot``."""
    if autopilot == "sas":
        return Vehicle
    if autopilot == "arduplane":
        from sitl_bridge.server.vehicle_arduplane import ArduPlaneVehicle
        return ArduPlaneVehicle
    if autopilot == "px4":
        from sitl_bridge.server.vehicle_px4 import Px4Vehicle
        return Px4Vehicle
    raise ScenarioError(f"unknown autopilot {autopilot!r}; valid: sas, arduplane, px4")
