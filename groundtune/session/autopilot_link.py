"""The ground station's side of a real autopilot (ArduPilot Plane, PX4): modes, arming rules,
stick excitation, flight-condition checks and the pitch-attitude identification.

:class:`AutopilotLink` is created by the live driver (:mod:`groundtune.session.app`) when the
vehicle profile's autopilot is ``ardupilot`` or ``px4``; it drives the sans-I/O pieces of
:mod:`groundtune.protocol.flight_modes`, :mod:`~groundtune.protocol.stick_stream` and
:mod:`~groundtune.protocol.flight_condition` over the connection:

- :meth:`prepare`: reads the parameters the stick mapping needs, checks the arming rule of the
  scenario (``[vehicle] arming``: ``leave`` never touches it, ``require_armed`` refuses a
  disarmed vehicle, ``arm`` may arm a disarmed one at the start; the tool never disarms), and
  sets the scenario's ``[vehicle] mode`` with MAV_CMD_DO_SET_MODE, confirmed by HEARTBEAT.
- :meth:`stream`: plays the maneuver as RC_CHANNELS_OVERRIDE (ArduPilot, from the ground-station
  system id) or MANUAL_CONTROL (PX4, throttle held at the measured value), paced on vehicle time:
  a frame goes out as each timestamped vehicle message arrives (at most one per 20 ms of
  vehicle time), so the pace follows the vehicle's clock, not the ground station's loop. The
  lead (less 0.5 s) plays the end of the periodic multisine, faded in, so that the identified
  period is flown in steady state, as the truth's periodic measurement is.
- :meth:`condition_before` / :meth:`condition_during`: the flight condition before a maneuver
  (waiting up to ``[flight] condition_wait_s`` for it) and over the flown window.
- :meth:`identify`: the maneuver's theta/theta_cmd from the *reported* stick and attitude,
  fitted by :mod:`groundtune.core.attitude_es`.
- :meth:`restore`: releases the stick and restores the pre-session mode (at the end, on abort,
  on Ctrl-C; the gains are restored by the session machine).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from groundtune.core.attitude_es import (
    AttitudeEsIdentification,
    AttitudeEsOptions,
    AttitudeRecord,
    identify_attitude_es,
)
from groundtune.core.excitation import ExcitationSignal, generate
from groundtune.core.maneuvers import Window, resample
from groundtune.core.tuner import observation_from_identification
from groundtune.errors import DataError, GroundtuneError, LinkError, ScenarioError
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.link.telemetry import Telemetry
from groundtune.protocol import session as ses
from groundtune.protocol.flight_condition import ConditionVerdict, FlightCondition, check_condition
from groundtune.protocol.flight_modes import (
    MAV_CMD_DO_SET_MODE,
    FlightMode,
    ModeChange,
    flight_mode,
    is_armed,
    mode_name,
)
from groundtune.protocol.stick_stream import (
    StickFrame,
    StickStream,
    arduplane_demand_of_pwm,
    px4_demand_of_x,
)
from groundtune.session.scenario import Scenario

__all__ = ["AutopilotLink", "AUTOPILOTS", "ARDUPILOT_PARAMS", "PX4_PARAMS"]

AUTOPILOTS = ("ardupilot", "px4")
ARDUPILOT_PARAMS = ("RC2_MIN", "RC2_TRIM", "RC2_MAX", "RC2_REVERSED", "RC2_DZ",
                    "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG", "RC_OVERRIDE_TIME")
PX4_PARAMS = ("FW_MAN_P_MAX",)
MAV_CMD_COMPONENT_ARM_DISARM = 400
_STICK_PERIOD_S = 0.02  # vehicle seconds between stick frames (50 Hz; 150x inside 3 s)
_PREROLL_MARGIN_S = 0.5  # quiet stick at the start of the lead, before the periodic pre-roll
_MAX_GAP_S = 0.25  # largest gap accepted in the attitude or stick series of a maneuver
Say = Callable[[str], None]


class AutopilotLink:
    """Modes, arming, stick and condition for one ArduPilot/PX4 session (module docstring)."""

    def __init__(self, conn: Connection, params: ParamIO, tel: Telemetry, scenario: Scenario,
                 say: Say = print) -> None:
        self.conn, self.params, self.tel, self.scenario, self.say = (conn, params, tel,
                                                                     scenario, say)
        self.autopilot = tel.profile.autopilot
        if self.autopilot not in AUTOPILOTS:
            raise ScenarioError(f"profile {tel.profile.name!r}: autopilot {self.autopilot!r}; "
                                f"valid here: {', '.join(AUTOPILOTS)}")
        v, f = scenario.vehicle, scenario.flight
        self.mode: FlightMode | None = (flight_mode(self.autopilot, v["mode"]) if v["mode"]
                                        else None)
        self.arming: str = v["arming"]
        self.condition = FlightCondition(f["airspeed_m_s"], f["altitude_m"],
                                         f["airspeed_tol_m_s"], f["altitude_tol_m"],
                                         math.radians(f["max_roll_deg"]))
        self.values: dict[str, float] = {}
        self.custom_mode: int | None = None
        self.base_mode: int | None = None
        self.initial_mode: int | None = None
        self._change: ModeChange | None = None
        self._stream: StickStream | None = None
        self._stream_key: tuple[int, float] | None = None
        self._signal: ExcitationSignal | None = None
        self.frames_sent = 0
        conn.add_listener(self._on_message)

    # -- vehicle messages ---------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.conn.target_system:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.custom_mode, self.base_mode = int(msg.custom_mode), int(msg.base_mode)
            if self._change is not None:
                self._change.on_heartbeat(self.custom_mode)
        elif kind == "COMMAND_ACK" and int(msg.command) == MAV_CMD_DO_SET_MODE:
            if self._change is not None:
                self._change.on_ack(int(msg.result))
        t_ms = getattr(msg, "time_boot_ms", None)
        if self._stream is not None and t_ms is not None:  # paced by the vehicle's own clock
            self._tick(float(t_ms) / 1000.0)

    def drain(self, limit_s: float = 1.0) -> int:
        """Read every message already waiting (a backlog makes the newest telemetry time lag
        the vehicle's clock, and the stick would then be paced on stale time)."""
        end, count = time.monotonic() + limit_s, 0
        while time.monotonic() < end and self.conn.recv(0.0) is not None:
            count += 1
        return count

    def _wait_heartbeat(self, timeout_s: float = 5.0) -> None:
        end = time.monotonic() + timeout_s
        while self.custom_mode is None and time.monotonic() < end:
            self.conn.pump(0.05)
        if self.custom_mode is None:
            raise LinkError(f"no HEARTBEAT from system {self.conn.target_system} in "
                            f"{timeout_s:g} s: its mode and arming state are unknown")

    # -- start and end ------------------------------------------------------------------------
    def prepare(self) -> None:
        """Read the stick parameters, apply the arming rule, set and confirm the mode."""
        # the peak-factor optimisation takes seconds: once, first, then the backlog is read
        self._signal = generate(self.scenario.excitation_spec(), _STICK_PERIOD_S)
        self.drain()
        names = ARDUPILOT_PARAMS if self.autopilot == "ardupilot" else PX4_PARAMS
        self.values = {n: self.params.read(n) for n in names}
        self._check_gcs_sysid()
        self.drain()
        self._wait_heartbeat()
        self.initial_mode = self.custom_mode
        self.say(f"vehicle mode {mode_name(self.autopilot, self.custom_mode or 0)}, "
                 f"{'armed' if is_armed(self.base_mode or 0) else 'disarmed'}")
        self._apply_arming_rule()
        if self.mode is not None:
            self.set_mode(self.mode)
        self.drain()

    def excitation_signal(self) -> ExcitationSignal:
        """The scenario's excitation, generated once in :meth:`prepare`."""
        if self._signal is None:
            self._signal = generate(self.scenario.excitation_spec(), _STICK_PERIOD_S)
        return self._signal

    def _check_gcs_sysid(self) -> None:
        if self.autopilot != "ardupilot":
            return
        ours = int(self.conn.master.source_system)
        try:
            gcs = int(self.params.read("MAV_GCS_SYSID"))
        except GroundtuneError:
            self.say("  MAV_GCS_SYSID not readable: RC overrides are accepted only from the "
                     "vehicle's ground-station id (255 by default)")
            return
        if gcs != ours:
            raise ScenarioError(f"the vehicle accepts RC overrides only from MAV_GCS_SYSID = "
                                f"{gcs}, this ground station is system {ours}")

    def _apply_arming_rule(self) -> None:
        armed = is_armed(self.base_mode or 0)
        if armed or self.arming == "leave":
            return
        if self.arming == "require_armed":
            raise ScenarioError("the vehicle is disarmed and the scenario's [vehicle] arming = "
                                "'require_armed': arm it yourself (the tool never arms unless "
                                "arming = 'arm')")
        self.say("arming the vehicle ([vehicle] arming = 'arm')")
        self.conn.mav.command_long_send(self.conn.target_system, self.conn.target_component,
                                        MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0, 0, 0, 0, 0, 0, 0)
        end = time.monotonic() + 5.0
        while not is_armed(self.base_mode or 0) and time.monotonic() < end:
            self.conn.pump(0.05)
        if not is_armed(self.base_mode or 0):
            raise LinkError("the vehicle did not report itself armed within 5 s")

    def set_mode(self, mode: FlightMode, timeout_s: float = 15.0) -> None:
        """DO_SET_MODE until HEARTBEAT shows ``mode`` (LinkError naming it otherwise)."""
        self._change = change = ModeChange(mode, time.monotonic(), timeout_s=timeout_s)
        if self.custom_mode is not None:
            change.on_heartbeat(self.custom_mode)
        while change.status == "pending":
            cmd = change.poll(time.monotonic())
            if cmd is not None:
                p1, p2, p3 = cmd.params
                self.conn.mav.command_long_send(self.conn.target_system,
                                                self.conn.target_component, MAV_CMD_DO_SET_MODE,
                                                0, p1, p2, p3, 0, 0, 0, 0)
            self.conn.pump(0.05)
        self._change = None
        if change.status != "confirmed":
            raise LinkError(change.reason)
        self.say(f"mode {mode.name} confirmed by HEARTBEAT (custom_mode {self.custom_mode})")

    def restore(self) -> None:
        """Release the stick and put the pre-session mode back (best effort, said if not)."""
        self.release(self.tel.latest_time_s or 0.0)
        if self.initial_mode is None or self.mode is None:
            return
        if self.custom_mode is not None and self.custom_mode == self.initial_mode:
            return
        name = mode_name(self.autopilot, self.initial_mode)
        try:
            back = flight_mode(self.autopilot, name)
            if self.autopilot == "px4":
                back = FlightMode("px4", back.name, back.main, (self.initial_mode >> 24) & 0xFF)
            self.set_mode(back)
        except GroundtuneError as err:
            self.say(f"could not restore the pre-session mode {name}: {err}")

    # -- excitation ---------------------------------------------------------------------------
    def stream(self, now_s: float, playing: tuple[ExcitationSignal, float] | None) -> None:
        """Send the stick frame due at vehicle time ``now_s`` for the maneuver ``playing``
        (signal, start time); after it, the release frames."""
        if playing is not None and self._stream_key != (id(playing[0]), playing[1]):
            self._stream_key = (id(playing[0]), playing[1])
            preroll = max(0.0, float(self.scenario.excitation["lead_s"]) - _PREROLL_MARGIN_S)
            self._stream = StickStream(self._kind(), playing[0], playing[1], self.values,
                                       period_s=_STICK_PERIOD_S, throttle=self._throttle(),
                                       preroll_s=preroll)
        self._tick(now_s)

    def _tick(self, now_s: float) -> None:
        if self._stream is not None:
            frame = self._stream.frame(now_s)
            if frame is not None:
                self._send(frame)
            if self._stream.finished:
                self._stream = None

    def release(self, now_s: float) -> None:
        """Release the stick at once (abort, Ctrl-C, end)."""
        if self._stream is not None:
            self._send(self._stream.abort(now_s))
            self._stream = None
        elif self.autopilot == "ardupilot" and self.frames_sent:
            self._send(StickStream.release_frame("rc_override", now_s))

    def _kind(self) -> Any:
        return "rc_override" if self.autopilot == "ardupilot" else "manual_control"

    def _throttle(self) -> int:
        if "throttle_frac" not in self.tel.profile.sources:
            return 500
        now = self.tel.latest_time_s or 0.0
        thr = self.tel.series("throttle_frac").between(now - 2.0, now).values
        return int(round(1000.0 * float(np.median(thr)))) if thr.size else 500

    def _send(self, frame: StickFrame) -> None:
        c = self.conn
        if frame.kind == "rc_override":
            c.mav.rc_channels_override_send(c.target_system, c.target_component, *frame.values)
        else:
            c.mav.manual_control_send(c.target_system, *frame.values, 0)
        self.frames_sent += 1

    # -- flight condition ---------------------------------------------------------------------
    def _verdict(self, t0_s: float, t1_s: float) -> ConditionVerdict:
        def values(name: str) -> Any:
            if name not in self.tel.profile.sources:
                return None
            return self.tel.series(name).between(t0_s, t1_s).values

        return check_condition(self.condition, airspeed_m_s=values("airspeed_m_s"),
                               altitude_m=values("altitude_m"), roll_rad=values("roll_rad"))

    def condition_before(self, window_s: float = 2.0) -> ConditionVerdict:
        """The condition over the last ``window_s`` of telemetry, waiting up to
        ``[flight] condition_wait_s`` (vehicle time) for it to hold."""
        wait_s = float(self.scenario.flight["condition_wait_s"])
        self.drain()
        start = self.tel.latest_time_s or 0.0
        while True:
            now = self.tel.latest_time_s or 0.0
            verdict = self._verdict(now - window_s, now)
            if verdict.ok or now - start >= wait_s:
                return verdict
            self.conn.pump(0.1)

    def condition_during(self, window: Window) -> ConditionVerdict:
        """The condition over a flown maneuver window."""
        return self._verdict(window.t0_s, window.t1_s)

    # -- identification -----------------------------------------------------------------------
    def record(self, window: Window, dt_s: float = 0.02) -> AttitudeRecord:
        """theta and theta_cmd of a window on a uniform grid (DataError naming a gap)."""
        stick_name = "pitch_stick_us" if self.autopilot == "ardupilot" else "pitch_stick_x"
        theta = self.tel.series("theta_rad").between(window.t0_s - 0.1, window.t1_s + 0.1)
        stick = self.tel.series(stick_name).between(window.t0_s - 0.1, window.t1_s + 0.1)
        for name, s in (("theta_rad", theta), (stick_name, stick)):
            if s.t_s.size < 2 or s.t_s[0] > window.t0_s + _MAX_GAP_S or (
                    s.t_s[-1] < window.t1_s - _MAX_GAP_S):
                raise DataError(f"{name} does not cover the window {window.t0_s:.2f}-"
                                f"{window.t1_s:.2f} s")
            gap = float(np.max(np.diff(s.t_s)))
            if gap > _MAX_GAP_S:
                raise DataError(f"{name} has a {gap:.2f} s gap (limit {_MAX_GAP_S} s)")
        n = int(np.floor(window.duration_s / dt_s + 1e-9)) + 1
        grid = np.asarray(window.t0_s + dt_s * np.arange(n), dtype=np.float64)
        raw = resample(stick, grid)
        cmd = (arduplane_demand_of_pwm(raw, self.values) if self.autopilot == "ardupilot"
               else px4_demand_of_x(raw, self.values))
        return AttitudeRecord(grid, cmd, resample(theta, grid))

    def excitation_span(self, window: Window) -> Window:
        """The part of a maneuver window the excitation played in: its record harmonics are then
        the multisine's own lines (no leakage), the frequencies the truth is defined on."""
        e = self.scenario.excitation
        t0 = window.t0_s + float(e["lead_s"])
        return Window(t0, min(window.t1_s, t0 + float(e["duration_s"])), window.source)

    def identify(self, window: Window) -> AttitudeEsIdentification:
        """The attitude equivalent system of one maneuver (over its excitation span)."""
        lo, hi = self.scenario.identification["band_hz"]
        tau_max = float(self.scenario.safety["tau_max_s"])
        opts = AttitudeEsOptions(band_hz=(float(lo), float(hi)), tau_max_s=tau_max)
        return identify_attitude_es(self.record(self.excitation_span(window)), opts)

    def estimate_event(self, cmd: ses.Identify, now_s: float
                       ) -> tuple[ses.Event, AttitudeEsIdentification | None]:
        """The session event of a flown maneuver: EstimateFailed when the condition drifted
        (the maneuver is flown again) or the fit failed, else EstimateReady (with the fit)."""
        window = Window(cmd.start_s, cmd.end_s)
        verdict = self.condition_during(window)
        if not verdict.ok:
            return ses.EstimateFailed(now_s, cmd.maneuver, "flight condition drifted: "
                                      + "; ".join(verdict.reasons)), None
        try:
            idn = self.identify(window)
            rms = float(np.std(self.record(window).theta_cmd_rad))
        except GroundtuneError as err:
            return ses.EstimateFailed(now_s, cmd.maneuver, f"{type(err).__name__}: {err}"), None
        obs = observation_from_identification(idn, rms)
        # the tuner's parameter vector: the denominator (a1, a0) that the metrics come from
        # (the gain, delay and end terms do not enter gamma; the model_based fit pools these)
        obs = dataclasses.replace(obs, theta=idn.loes.theta[:2].copy(),
                                  theta_cov=idn.loes.cov[:2, :2].copy())
        return ses.EstimateReady(now_s, cmd.maneuver, obs), idn
