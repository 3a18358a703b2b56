"""MAVLink dialects of the autopilot personalities: which Vehicle serves which personality,
their parameter servers, the loop-tick stream cadence, and the mode/arming commands they share.

- "sas": :class:`sitl_bridge.server.vehicle.Vehicle` (unchanged).
- "arduplane": :class:`sitl_bridge.server.vehicle_arduplane.ArduPlaneVehicle`.
- "px4": :class:`sitl_bridge.server.vehicle_px4.Px4Vehicle`.

Shared by both autopilots (:class:`AutopilotVehicle`): MAV_CMD_DO_SET_MODE (param1 must carry
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; a mode the surrogate does not fly is DENIED with a
STATUSTEXT), SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM (arming accepted; disarming in flight
DENIED unless forced with param2 = 21196) — the vehicle never arms or disarms by itself — and
the parameter set pushed to the simulation's pitch loop after every accepted write.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.params import ParamServer
from sitl_bridge.server.telemetry import StreamScheduler
from sitl_bridge.server.vehicle import Outbox, Vehicle

__all__ = ["personality_params", "LoopTickScheduler", "AutopilotVehicle",
           "FORCE_DISARM_MAGIC"]

FORCE_DISARM_MAGIC = 21196.0


def personality_params(sim: Any, params_file: Path | None) -> ParamServer:
    """The parameter server of the simulation's personality, holding its pitch loop's values
    (then the parameter file, if it exists; SCHED_LOOP_RATE is the simulation's FCS rate)."""
    from sitl_bridge.personalities import get_personality

    personality = get_personality(sim.autopilot.name)
    params = ParamServer(personality.table, sim.autopilot.values, policy=personality.policy)
    if "SCHED_LOOP_RATE" in params:
        params.set("SCHED_LOOP_RATE", float(sim.config.fcs_rate_hz))
    if params_file is not None and Path(params_file).exists():
        params.load(params_file)
    return params


class LoopTickScheduler(StreamScheduler):
    """Streams sent from the main loop only, as ArduPilot does: each stream keeps a deadline
    advanced by its interval and goes out at the first loop tick at or after it. A 40-Hz stream
    on a 50-Hz loop goes out on four ticks in five (every fifth 20-ms slot empty)."""

    def __init__(self, rates_hz: dict[int, float] | None, loop_rate_hz: float) -> None:
        super().__init__(rates_hz)
        self.tick_us = int(round(1e6 / loop_rate_hz))

    def _tick_ceil(self, t_us: int) -> int:
        return -(-t_us // self.tick_us) * self.tick_us

    def set_interval(self, msg_id: int, interval_us: int, now_us: int) -> None:
        super().set_interval(msg_id, interval_us, now_us)
        self._next[msg_id] = now_us

    def next_due_us(self) -> int:
        due = [self._next[m] for m, i in self._interval.items() if i > 0]
        return self._tick_ceil(min(due)) if due else 1 << 62

    def pop_due(self, now_us: int) -> list[int]:
        out = []
        for msg_id, interval in self._interval.items():
            if interval > 0 and self._next[msg_id] <= now_us:
                out.append(msg_id)
                nxt = self._next[msg_id] + interval
                self._next[msg_id] = nxt if nxt > now_us else now_us + interval
        return out


class AutopilotVehicle(Vehicle):
    """What the ArduPlane and PX4 vehicles share (module docstring)."""

    HANDLERS = {**Vehicle.HANDLERS, "SET_MODE": "_set_mode_message"}
    COMMANDS = {k: v for k, v in Vehicle.COMMANDS.items() if k != mavlink.MAV_CMD_USER_1}
    COMMANDS.update({mavlink.MAV_CMD_DO_SET_MODE: "_cmd_do_set_mode",
                     mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "_cmd_arm_disarm"})

    @property
    def autopilot(self) -> Any:
        """The simulation's pitch loop (its mode, arming state and parameter values)."""
        return self.sim.autopilot

    def sync_gains_to_sim(self) -> None:
        """Push every parameter value to the simulation's pitch loop."""
        self.sim.autopilot.set_params(self.params.as_dict())

    def mode_by_number(self, number: int, sub_mode: int = 0) -> str | None:
        """The mode name of a custom mode number (None if unknown)."""
        for name, value in self.autopilot.personality.modes.items():
            if value == number:
                return str(name)
        return None

    def _change_mode(self, msg: Any, base_mode: float, number: int, sub_mode: int,
                     out: Outbox) -> int:
        if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   "Mode change needs CUSTOM_MODE_ENABLED"))
            return int(mavlink.MAV_RESULT_DENIED)
        name = self.mode_by_number(number, sub_mode)
        if name is None or name not in self.autopilot.personality.flown_modes:
            flown = "/".join(self.autopilot.personality.flown_modes)
            label = name or str(number)
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   f"Mode {label} not flown here ({flown})"))
            return int(mavlink.MAV_RESULT_DENIED)
        self.autopilot.set_mode(name)
        out[1](self.heartbeat())
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def _cmd_do_set_mode(self, msg: Any, args: list[float], out: Outbox) -> None:
        if not all(math.isfinite(a) for a in args[:3]):
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        result = self._change_mode(msg, args[0], int(args[1]), int(args[2]), out)
        out[0](self._ack(msg, msg.command, result))

    def _set_mode_message(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if self._for_us(msg.target_system):
            self._change_mode(msg, msg.base_mode, int(msg.custom_mode) & 0xFFFF, 0, out)

    def _cmd_arm_disarm(self, msg: Any, args: list[float], out: Outbox) -> None:
        arm, force = args[0] == 1.0, args[1] == FORCE_DISARM_MAGIC
        if not arm and self.autopilot.armed and not force:
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   "Disarm denied: flying (force 21196)"))
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        self.autopilot.armed = arm
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))
        out[1](self.heartbeat())

    def _push_param(self, name: str) -> None:
        self.sim.autopilot.set_params({name: self.params.get(name)})
