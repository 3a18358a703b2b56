"""What the SITL vehicle does with each incoming MAVLink message (transport-independent).

Handled (system 1, component 1; target 0 = broadcast is accepted too):

- PARAM_REQUEST_LIST → every PARAM_VALUE (one pass per channel at a time; repeats coalesce).
- PARAM_REQUEST_READ by name (param_index = -1) or index → PARAM_VALUE; unknown → PARAM_ERROR
  DOES_NOT_EXIST.
- PARAM_SET → accepted: PARAM_VALUE with the new value to every channel; refused (out of range,
  non-finite, wrong type, ordering): PARAM_VALUE with the unchanged value, PARAM_ERROR and a
  STATUSTEXT giving the reason; unknown name: PARAM_ERROR DOES_NOT_EXIST only.
- MANUAL_CONTROL (target 1) → held stick from x (see :mod:`sitl_bridge.server.mapping`).
- COMMAND_LONG / COMMAND_INT: SET_MESSAGE_INTERVAL (511), GET_MESSAGE_INTERVAL (510),
  REQUEST_MESSAGE (512; AUTOPILOT_VERSION and the streams), REQUEST_AUTOPILOT_CAPABILITIES (520),
  PREFLIGHT_STORAGE (245; param1 0 = load, 1 = save the parameter file), MAV_CMD_USER_1 (31010)
  onboard excitation; others → COMMAND_ACK UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundtune.errors import GroundtuneError
from sitl_bridge.params import ParamServer, SetResult, decode_param_id
from sitl_bridge.server.excitation import make_spec
from sitl_bridge.server.mapping import manual_x_to_eta
from sitl_bridge.server.telemetry import (
    DEFAULT_RATES_HZ,
    MAX_RATE_HZ,
    STREAM_NAMES,
    Frame,
    StreamScheduler,
    Values,
    encode_stream,
    heartbeat,
)

__all__ = ["Vehicle", "Outbox"]

SYSTEM_ID, COMPONENT_ID = 1, 1
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
_SAS = ("SAS_KALPHA", "SAS_KQ")

#: (reply to the requester, broadcast to every channel) of one message.
Outbox = tuple[Callable[[Any], None], Callable[[Any], None]]


class Vehicle:
    """State and message handlers of the SITL vehicle.

    Parameters
    ----------
    sim : Simulation-like
        The plant (docs/contracts.md interface).
    params : ParamServer
        The parameter table; SAS_* are pushed to ``sim`` when they change.
    scheduler : StreamScheduler
        The telemetry stream intervals (changed by SET_MESSAGE_INTERVAL).
    clock_us : callable
        Current vehicle time [µs].
    params_file : Path, optional
        Where PREFLIGHT_STORAGE loads/saves.
    """

    #: Streamable messages (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE) and their default rates.
    STREAMS: dict[int, str] = STREAM_NAMES
    DEFAULT_RATES: dict[int, float] = DEFAULT_RATES_HZ
    #: Message type → handler method name.
    HANDLERS: dict[str, str] = {
        "PARAM_REQUEST_LIST": "_param_request_list",
        "PARAM_REQUEST_READ": "_param_request_read",
        "PARAM_SET": "_param_set",
        "MANUAL_CONTROL": "_manual_control",
        "COMMAND_LONG": "_command",
        "COMMAND_INT": "_command",
    }
    #: MAV_CMD → handler method name.
    COMMANDS: dict[int, str] = {
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "_cmd_set_interval",
        mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: "_cmd_get_interval",
        mavlink.MAV_CMD_REQUEST_MESSAGE: "_cmd_request_message",
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: "_cmd_capabilities",
        mavlink.MAV_CMD_PREFLIGHT_STORAGE: "_cmd_storage",
        mavlink.MAV_CMD_USER_1: "_cmd_excitation",
    }

    def __init__(self, sim: Any, params: ParamServer, scheduler: StreamScheduler,
                 clock_us: Callable[[], int], params_file: Path | None = None) -> None:
        self.sim, self.params, self.scheduler = sim, params, scheduler
        self._clock_us = clock_us
        self._params_file = params_file
        self.mav = mavlink.MAVLink(None, SYSTEM_ID, COMPONENT_ID)  # encoder only
        self.exc_id = 0
        self.exc_running = 0
        self.counters: dict[str, int] = {"param_refused": 0, "manual_control": 0,
                                         "commands": 0, "ignored_target": 0}
        self.pending_lists: set[int] = set()
        self.one_shot: list[tuple[int, Callable[[Any], None]]] = []
        self.sync_gains_to_sim()

    # --- dialect hooks (overridden by the autopilot personalities) -----------------------------
    @classmethod
    def make_scheduler(cls, rates_hz: dict[int, float] | None, loop_rate_hz: float
                       ) -> StreamScheduler:
        """The telemetry scheduler of this dialect (rates by message id; None: defaults)."""
        return StreamScheduler(rates_hz)

    def encode(self, msg_id: int, sample: Any, frame: Frame) -> Values:
        """Field values of stream ``msg_id``."""
        return encode_stream(msg_id, sample, frame)

    def heartbeat(self) -> Any:
        """This vehicle's HEARTBEAT."""
        return heartbeat(self.mav)

    def poll(self, now_us: int, broadcast: Callable[[Any], None]) -> None:
        """Called after every simulation step (timeouts, end of maneuvers)."""
        self.poll_excitation_end(broadcast)

    # --- helpers -----------------------------------------------------------------------------
    def sync_gains_to_sim(self) -> None:
        """Push SAS_KALPHA and SAS_KQ to the simulation."""
        self.sim.set_gains(self.params.get("SAS_KALPHA"), self.params.get("SAS_KQ"))

    def param_value(self, index: int) -> Any:
        """PARAM_VALUE of the parameter at ``index``."""
        spec, value = self.params.at(index)
        return self.mav.param_value_encode(spec.name.encode("ascii"), value, int(spec.ptype),
                                           self.params.count, index)

    def statustext(self, severity: int, text: str) -> Any:
        """STATUSTEXT (at most 50 characters)."""
        return self.mav.statustext_encode(severity, text[:50].encode("ascii", "replace"))

    def _ack(self, msg: Any, command: int, result: int) -> Any:
        return self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                           msg.get_srcComponent())

    @staticmethod
    def _for_us(target_system: int, target_component: int | None = None) -> bool:
        ok_sys = target_system in (0, SYSTEM_ID)
        return ok_sys and (target_component is None or target_component in (0, COMPONENT_ID))

    # --- dispatch ----------------------------------------------------------------------------
    def handle(self, msg: Any, channel_key: int, out: Outbox) -> None:
        """Act on one incoming message; answers go through ``out``."""
        handler = self.HANDLERS.get(msg.get_type())
        if handler is not None:
            getattr(self, handler)(msg, channel_key, out)

    def _param_request_list(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            self.pending_lists.add(channel_key)

    def _param_request_read(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        name = decode_param_id(msg.param_id)
        index = self.params.index_of(name) if msg.param_index < 0 else msg.param_index
        if 0 <= index < self.params.count:
            out[0](self.param_value(index))
        else:
            out[0](self.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                               name.encode("ascii", "replace")[:16],
                                               msg.param_index,
                                               mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST))

    def _param_set(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters["ignored_target"] += 1
            return
        result = self.params.set(msg.param_id, float(msg.param_value), int(msg.param_type))
        if result.accepted:
            if result.name in _SAS:
                self.sync_gains_to_sim()
            out[1](self.param_value(result.index))
            return
        self.counters["param_refused"] += 1
        self._refuse(msg, result, out)

    def _refuse(self, msg: Any, result: SetResult, out: Outbox) -> None:
        if result.index >= 0:
            out[1](self.param_value(result.index))
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   f"Param write denied ({result.name})"))
        out[0](self.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                           result.name.encode("ascii", "replace")[:16],
                                           result.index, int(result.error)))
        out[0](self.statustext(mavlink.MAV_SEVERITY_INFO, result.reason))

    def _manual_control(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target):
            return
        if msg.x == 32767:  # INT16_MAX: axis unused
            return
        self.counters["manual_control"] += 1
        self.sim.set_pilot_stick(manual_x_to_eta(msg.x, self.params))

    def _command(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.counters["commands"] += 1
        args = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_LONG":
            args += [msg.param5, msg.param6, msg.param7]
        else:
            args += [float(msg.x), float(msg.y), float(msg.z)]
        handler = self.COMMANDS.get(msg.command)
        if handler is None:
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_UNSUPPORTED))
            return
        getattr(self, handler)(msg, [float(a) for a in args], out)

    # --- commands ----------------------------------------------------------------------------
    def _cmd_set_interval(self, msg: Any, args: list[float], out: Outbox) -> None:
        msg_id, interval = int(args[0]), args[1]
        if msg_id not in self.STREAMS:
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   f"Message {msg_id} not streamable"))
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        if 0 < interval < 1e6 / MAX_RATE_HZ or not math.isfinite(interval):
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Requested rate {interval:g}us"
                                   f" too fast (max {MAX_RATE_HZ:g}Hz)"))
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        self.scheduler.set_interval(msg_id, int(round(interval)) if interval > 0 else
                                    int(interval), self._clock_us())
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))

    def _cmd_get_interval(self, msg: Any, args: list[float], out: Outbox) -> None:
        msg_id = int(args[0])
        if msg_id not in self.STREAMS:
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        interval = self.scheduler.interval_us(msg_id)
        out[0](self.mav.message_interval_encode(msg_id, interval if interval > 0 else -1))
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))

    def autopilot_version(self) -> Any:
        """AUTOPILOT_VERSION (capabilities: MAVLink 2, C-cast parameters, COMMAND_INT)."""
        return self.mav.autopilot_version_encode(CAPABILITIES, 0x00010000, 0, 0, 0, [0] * 8,
                                                 [0] * 8, [0] * 8, 0, 0, 1)

    def _cmd_request_message(self, msg: Any, args: list[float], out: Outbox) -> None:
        msg_id = int(args[0])
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))
            out[0](self.autopilot_version())
        elif msg_id in self.STREAMS:
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))
            self.one_shot.append((msg_id, out[0]))
        else:
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_UNSUPPORTED))

    def _cmd_capabilities(self, msg: Any, args: list[float], out: Outbox) -> None:
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))
        out[0](self.autopilot_version())

    def _cmd_storage(self, msg: Any, args: list[float], out: Outbox) -> None:
        action = int(args[0])
        if self._params_file is None or action not in (0, 1):
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        try:
            if action == 0:
                self.params.load(self._params_file)
                self.sync_gains_to_sim()
            else:
                self.params.save(self._params_file)
        except (GroundtuneError, OSError) as err:
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING, str(err)))
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_FAILED))
            return
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))

    def _cmd_excitation(self, msg: Any, args: list[float], out: Outbox) -> None:
        if self.sim.excitation_active:
            self._deny(msg, out, f"EXC denied: maneuver {self.exc_running} running")
            return
        try:
            spec = make_spec(args[:7], self.params)
            self.sim.start_excitation(spec)
        except (GroundtuneError, ValueError, TypeError) as err:
            self._deny(msg, out, f"EXC denied: {err}")
            return
        self.exc_id += 1
        self.exc_running = self.exc_id
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_ACCEPTED))
        out[1](self.statustext(mavlink.MAV_SEVERITY_NOTICE, f"EXC START {self.exc_id}"))
        out[1](self.statustext(mavlink.MAV_SEVERITY_INFO,
                               f"EXC {self.exc_id}: {spec.shape} "
                               f"{math.degrees(spec.amplitude_rad):.2f}deg "
                               f"{spec.duration_s:g}s {spec.f_min_hz:g}-{spec.f_max_hz:g}Hz"
                               + (f" pair gap {spec.sign_pair_gap_s:g}s"
                                  if spec.sign_pair_gap_s > 0 else "")
                               + (f" pre-roll {spec.preroll_s:g}s"
                                  if spec.preroll_s > 0 else "")))
        out[1](self.exc_value())

    def _deny(self, msg: Any, out: Outbox, reason: str) -> None:
        out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING, reason))
        out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))

    def exc_value(self) -> Any:
        """NAMED_VALUE_INT EXC_ID now (vehicle time)."""
        return self.mav.named_value_int_encode(int(round(self._clock_us() / 1000)) & 0xFFFFFFFF,
                                               b"EXC_ID", self.exc_running)

    def poll_excitation_end(self, broadcast: Callable[[Any], None]) -> None:
        """Report the end of the running maneuver (STATUSTEXT, EXC_ID 0)."""
        if self.exc_running and not self.sim.excitation_active:
            done, self.exc_running = self.exc_running, 0
            broadcast(self.statustext(mavlink.MAV_SEVERITY_NOTICE, f"EXC END {done}"))
            broadcast(self.exc_value())
