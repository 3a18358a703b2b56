"""Flight modes of real autopilots: names <-> HEARTBEAT custom_mode, and a sans-I/O mode change.

ArduPlane numbers its modes in ``custom_mode`` (MANUAL 0, STABILIZE 2, ACRO 4, FBWA 5, FBWB 6,
...). PX4 packs ``main_mode << 16 | sub_mode << 24`` (MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4,
ACRO 5, OFFBOARD 6, STABILIZED 7). Both accept ``MAV_CMD_DO_SET_MODE`` (176) with
``param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` (1), ``param2`` the (main) mode and, for PX4,
``param3`` the sub mode (../shared/notes/ardupilot-sitl.md and px4-sitl.md, "Modes").

A COMMAND_ACK ACCEPTED is not the confirmation: :class:`ModeChange` waits for the mode in the
vehicle's HEARTBEAT, re-sends the command every ``retry_s`` and fails after ``timeout_s`` (time
passed in by the caller, any monotonic clock). It never touches arming: the base_mode's armed
flag is only reported (:func:`is_armed`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from groundtune.errors import ScenarioError

__all__ = ["MAV_CMD_DO_SET_MODE", "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED", "MAV_MODE_FLAG_SAFETY_ARMED",
           "ARDUPLANE_MODES", "PX4_MAIN_MODES", "FlightMode", "flight_mode", "mode_name",
           "is_armed", "SetModeCommand", "ModeChange", "ModeStatus"]

MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

ARDUPLANE_MODES: dict[str, int] = {
    "MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
    "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13,
    "GUIDED": 15, "INITIALISING": 16,
}
PX4_MAIN_MODES: dict[str, int] = {
    "MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
}
_TABLES = {"ardupilot": ARDUPLANE_MODES, "px4": PX4_MAIN_MODES}

ModeStatus = Literal["pending", "confirmed", "failed"]


@dataclass(frozen=True)
class FlightMode:
    """A mode of one autopilot family: its name and how it reads in HEARTBEAT.custom_mode."""

    autopilot: str
    name: str
    main: int
    sub: int = 0

    @property
    def custom_mode(self) -> int:
        """The HEARTBEAT custom_mode of this mode."""
        if self.autopilot == "px4":
            return (self.main << 16) | (self.sub << 24)
        return self.main

    def matches(self, custom_mode: int) -> bool:
        """Whether a HEARTBEAT custom_mode is this mode (PX4: main mode, and sub mode if set)."""
        if self.autopilot == "px4":
            main, sub = (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF
            return main == self.main and (self.sub == 0 or sub == self.sub)
        return int(custom_mode) == self.main

    def command_params(self) -> tuple[float, float, float]:
        """DO_SET_MODE param1..param3."""
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(self.main), float(self.sub)


def flight_mode(autopilot: str, name: str) -> FlightMode:
    """The mode ``name`` of ``autopilot`` ("ardupilot" or "px4"); ScenarioError if unknown."""
    table = _TABLES.get(autopilot)
    if table is None:
        raise ScenarioError(f"flight modes of autopilot {autopilot!r} are unknown; valid: "
                            f"{', '.join(_TABLES)}")
    key = name.upper()
    if key not in table:
        raise ScenarioError(f"{autopilot} has no flight mode {name!r}; valid: {', '.join(table)}")
    return FlightMode(autopilot, key, table[key])


def mode_name(autopilot: str, custom_mode: int) -> str:
    """The name of a HEARTBEAT custom_mode (``"custom_mode N"`` when not in the table)."""
    table = _TABLES.get(autopilot, {})
    value = (int(custom_mode) >> 16) & 0xFF if autopilot == "px4" else int(custom_mode)
    for name, number in table.items():
        if number == value:
            return name
    return f"custom_mode {int(custom_mode)}"


def is_armed(base_mode: int) -> bool:
    """The armed flag of a HEARTBEAT base_mode."""
    return bool(int(base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass(frozen=True)
class SetModeCommand:
    """Send COMMAND_LONG DO_SET_MODE with these parameters (attempt counts from 1)."""

    mode: FlightMode
    params: tuple[float, float, float]
    attempt: int


class ModeChange:
    """One mode request until the vehicle's HEARTBEAT shows it (sans-I/O; time passed in)."""

    def __init__(self, mode: FlightMode, now_s: float, *, retry_s: float = 1.0,
                 timeout_s: float = 6.0) -> None:
        if not 0.0 < retry_s <= timeout_s:
            raise ScenarioError(f"need 0 < retry_s <= timeout_s, got {retry_s!r}, {timeout_s!r}")
        self.mode, self.retry_s = mode, retry_s
        self.deadline_s = now_s + timeout_s
        self.status: ModeStatus = "pending"
        self.reason = ""
        self.attempts = 0
        self._next_send_s = now_s
        self._denials: list[int] = []

    def poll(self, now_s: float) -> SetModeCommand | None:
        """The command to send now, if any (first call, then every ``retry_s``)."""
        if self.status != "pending":
            return None
        if now_s >= self.deadline_s:
            self.status = "failed"
            denied = f" (COMMAND_ACK results {self._denials})" if self._denials else ""
            self.reason = (f"mode {self.mode.name} not shown by HEARTBEAT after "
                           f"{self.attempts} DO_SET_MODE{denied}")
            return None
        if now_s < self._next_send_s:
            return None
        self.attempts += 1
        self._next_send_s = now_s + self.retry_s
        return SetModeCommand(self.mode, self.mode.command_params(), self.attempts)

    def on_heartbeat(self, custom_mode: int) -> None:
        """A vehicle HEARTBEAT: confirmed when it shows the mode."""
        if self.status == "pending" and self.mode.matches(custom_mode):
            self.status = "confirmed"

    def on_ack(self, result: int) -> None:
        """A COMMAND_ACK for DO_SET_MODE (a denial is kept for the failure reason)."""
        if int(result) != 0:
            self._denials.append(int(result))
