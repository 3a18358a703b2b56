"""The live driver's excitation role: start a maneuver on the vehicle and see it end.

:class:`ExcitationHandling` is mixed into :class:`groundtune.session.live_driver.LiveDriver`. It
sends the onboard excitation command (MAV_CMD_USER_1) and confirms it by its COMMAND_ACK or, when
a radio lost the ack, by the vehicle's excitation marker; streams the stick from the ground for
``source = "gcs"``; and finds the maneuver's window in the telemetry once the vehicle has flown
it (markers, stick activity, or the plan's length after a radio cut over the marker's end).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from groundtune.core import excitation as exc
from groundtune.core.maneuvers import Window
from groundtune.errors import GroundtuneError, LinkLost
from groundtune.link.connection import Connection
from groundtune.link.telemetry import Telemetry, find_windows
from groundtune.protocol import session as ses
from groundtune.session.autopilot_link import AutopilotLink
from groundtune.session.link_patience import catch_up
from groundtune.session.scenario import Scenario

MAV_CMD_USER_1 = 31010
_ACK_TRIES = 8  # a radio losing 20 % each way answers 64 % of the tries; one 3-s cut spans 3
_ACK_TIMEOUT_S = 1.0  # wall seconds per try, counted once the backlog of telemetry is read
_ACK_MAX_WAIT_S = 10.0  # wall seconds per try at most (a ground station that never catches up)
_ANSWER_S = 0.2  # wall seconds the vehicle is given to answer before a drained socket counts
_FRAME_PERIOD_S = 0.02  # vehicle seconds between streamed MANUAL_CONTROL frames (the telemetry's
#                         50 Hz: the reported stick changes at most once per sample; ~1.2 kB/s)
_STREAM_SLICE_S = 0.002  # wall seconds of receiving between frame checks while streaming (at
#                          5x, once per 10-ms receive the vehicle held each value 0.06 s)


class ExcitationHandling:
    """Starting, streaming and ending maneuvers (a mixin of the live driver)."""

    conn: Connection
    tel: Telemetry
    scenario: Scenario
    autopilot: AutopilotLink | None
    _exciting: tuple[int, float, ses.ExcitationPlan] | None
    _streaming: tuple[exc.ExcitationSignal, float] | None
    _streamed: tuple[int, exc.ExcitationSignal, float] | None
    _last_frame_s: float | None = None  # vehicle time of the latest streamed MANUAL_CONTROL
    _roles: dict[int, str]
    say: Callable[[str], None]
    _acks: list[Any]
    _ack_times: list[float]
    _ack_time_s: float | None
    _link_lost: bool

    if TYPE_CHECKING:  # provided by the driver and its other roles
        def now(self) -> float: ...
        def feed(self, event: ses.Event) -> None: ...
        def _lost(self, err: LinkLost) -> None: ...
        def _live_estimate(self, maneuver: int, t_start: float, *, window_done: bool = False,
                           flown: ses.ExcitationPlan | None = None) -> None: ...

    def _start_excitation(self, cmd: ses.StartExcitation) -> None:
        self._roles[cmd.maneuver] = cmd.role
        self.say(f"maneuver {cmd.maneuver + 1} ({cmd.role}, attempt {cmd.attempt}): {cmd.note}")
        plan = cmd.excitation
        catch_up(self.conn)  # send at the vehicle's present, not behind a backlog
        t_sent = self.now()  # before the command: its ack may come after the maneuver began
        if cmd.source == "onboard":
            refusal = self._command_excitation(plan, t_sent)
            if refusal is not None and self._marker_on() and not self._marker_started(t_sent):
                # denied as "running": an earlier maneuver (whose window a radio cut spoiled)
                # is still being flown; once it ended, the command is sent again
                self.say(f"  {refusal}: the vehicle still flies an earlier maneuver; waiting "
                         "for its end")
                if self._await_marker_off(self.now() + plan.window_s):
                    t_sent = self.now()
                    refusal = self._command_excitation(plan, t_sent)
            if refusal is not None and self._marker_started(t_sent):
                self.say(f"  {refusal}, but the vehicle's excitation marker shows a new "
                         "maneuver running (an earlier try got through): continuing")
                refusal = None
            if refusal is not None and not self.conn.link_ok and not self._link_lost:
                self._lost(LinkLost(f"no COMMAND_ACK and the vehicle silent for the link "
                                    f"timeout ({self.conn.link_timeout_s:g} s)"))
                return
            if refusal is not None:
                self.feed(ses.ExcitationRefused(self.now(), refusal))
                return
            self.feed(ses.ExcitationStarted(self._ack_time_s or self.now(), cmd.maneuver))
        elif cmd.source == "gcs":
            if self.autopilot is not None:
                verdict = self.autopilot.condition_before()
                if not verdict.ok:
                    self.feed(ses.ExcitationRefused(self.now(), "flight condition not held: "
                                                    + "; ".join(verdict.reasons)))
                    return
                signal = self.autopilot.excitation_signal()
            else:
                signal = exc.generate(self.scenario.excitation_spec(), 0.02)
            self._streaming = (signal, self.now() + plan.lead_s)
            self._streamed = (cmd.maneuver, signal, self._streaming[1])
            self._last_frame_s = None
            # the ground station starts this maneuver itself: its deadline counts from here,
            # not from the command (catching up with the telemetry may have taken vehicle time)
            self.feed(ses.ExcitationStarted(self.now(), cmd.maneuver))
        else:
            self.say("  pilot: fly the maneuver now (stick activity is detected)")
        self._exciting = (cmd.maneuver, t_sent, plan)

    def _marker_started(self, t_sent: float, wait_s: float = 0.3) -> bool:
        """The excitation marker shows a new maneuver (a higher id) since ``t_sent``.

        A try whose ack was lost is denied on the next try as "running": the marker tells.
        """
        if "excitation_id" not in self.tel.profile.sources:
            return False
        self.conn.pump(wait_s)
        marker = self.tel.series("excitation_id")
        before = marker.values[marker.t_s < t_sent]
        since = marker.values[marker.t_s >= t_sent]
        return bool(since.size) and float(since.max()) > float(before.max(initial=0.0))

    def _command_excitation(self, plan: ses.ExcitationPlan, t_sent: float) -> str | None:
        """COMMAND_LONG MAV_CMD_USER_1; None when accepted, else the reason."""
        code = exc.SHAPE_CODES[plan.shape]
        self._acks.clear()  # a late ack of an earlier try counts too
        self._ack_times.clear()
        self._ack_time_s = None
        for attempt in range(_ACK_TRIES):
            if attempt and self._marker_started(t_sent, 0.0):
                return None  # the ack was lost, the maneuver runs: do not start a second one
            self.conn.mav.command_long_send(
                self.conn.target_system, self.conn.target_component, MAV_CMD_USER_1, 0,
                float(code), math.degrees(plan.amplitude_rad), plan.duration_s, plan.f_min_hz,
                plan.f_max_hz, plan.sign_pair_gap_s, plan.spec_preroll_s)
            self._await_ack()
            if not self._acks and not self.conn.link_ok:
                return "link lost while waiting for the COMMAND_ACK"
            if self._acks:  # a duplicated command is denied as "running": one accept is enough
                results = [int(a.result) for a in self._acks]
                if 0 in results:
                    self._ack_time_s = self._ack_times[results.index(0)]
                    return None
                return f"COMMAND_ACK result {results[-1]}"
        return "no COMMAND_ACK for the excitation command"

    def _await_ack(self) -> None:
        """Read until an ack comes, or until ``_ACK_TIMEOUT_S`` of wall time passed *and* the
        socket was found empty ``_ANSWER_S`` after the send: a backlog of telemetry the ground
        station is still reading may hold the ack, so its reading time does not count."""
        sent = time.monotonic()
        drained_after_answer = False
        while not self._acks and self.conn.link_ok:
            now = time.monotonic()
            if now - sent >= _ACK_MAX_WAIT_S or (now - sent >= _ACK_TIMEOUT_S
                                                  and drained_after_answer):
                return
            if self.conn.recv(0.01) is None and time.monotonic() - sent >= _ANSWER_S:
                drained_after_answer = True

    def _pump_streaming(self, duration_s: float) -> None:
        """Receive for ``duration_s`` wall seconds; while a stick is streamed, in slices, with
        each frame sent when it is due in between (and once at the end in any case)."""
        if self._streaming is not None:
            end = time.monotonic() + duration_s
            while (left := end - time.monotonic()) > _STREAM_SLICE_S:
                self.conn.pump(_STREAM_SLICE_S)
                self._stream_stick()
            duration_s = max(0.0, left)
        self.conn.pump(duration_s)
        self._stream_stick()

    def _stream_stick(self) -> None:
        if self.autopilot is not None:
            self.autopilot.stream(self.now(), self._streaming)
            return
        if self._streaming is None:
            return
        now = self.now()
        if self._last_frame_s is not None and 0.0 <= now - self._last_frame_s < _FRAME_PERIOD_S:
            return
        self._last_frame_s = now
        signal, t0 = self._streaming
        u = float(exc.sample(signal, now - t0))
        limit = math.radians(float(self.tel.params.get("STK_ELEV_MAX", 25.0)))
        x = int(round(max(-1.0, min(1.0, u / limit)) * 1000.0))
        self.conn.mav.manual_control_send(self.conn.target_system, x, 0, 500, 0, 0)

    def _poll_excitation(self) -> None:
        if self._exciting is None:
            return
        maneuver, t_start, plan = self._exciting
        window = self._completed_window(t_start, plan)
        self._live_estimate(maneuver, t_start, window_done=window is not None, flown=plan)
        if window is not None:
            self._exciting = self._streaming = None
            self.feed(ses.ManeuverWindowReady(self.now(), maneuver, window.t0_s, window.t1_s))

    def _completed_window(self, t_start: float, plan: ses.ExcitationPlan) -> Window | None:
        now = self.now()
        if self._streaming is not None:
            t0 = self._streaming[1] - plan.lead_s
            t1 = t0 + plan.window_s
            return Window(t0, t1, "explicit") if now >= t1 else None
        mode = "markers" if self.scenario.excitation.get("source") == "onboard" else "stick"
        try:
            wins = find_windows(self.tel, mode, lead_s=plan.lead_s, tail_s=plan.tail_s)
        except GroundtuneError:
            return None
        fresh = [w for w in wins if w.t0_s + plan.lead_s >= t_start - 0.5]
        if not fresh:
            return None
        # A marker's end seen late (a radio cut over it) is not the maneuver's end: the plan's
        # length is. The window check then judges the gap, instead of the state timing out. A
        # marker still on at its newest sample has not ended (its samples after a cut may
        # not have come yet): the plan's length only.
        w = fresh[-1]
        running = mode == "markers" and self._marker_on()
        t1 = w.t0_s + plan.window_s if running else min(w.t1_s, w.t0_s + plan.window_s)
        return Window(w.t0_s, t1, w.source, w.label) if now >= t1 else None

    def _await_marker_off(self, until_s: float, max_wall_s: float = 120.0) -> bool:
        """Read telemetry until the marker is off (True), vehicle time ``until_s`` or
        ``max_wall_s`` (False)."""
        end = time.monotonic() + max_wall_s
        while self._marker_on():
            if self.now() >= until_s or time.monotonic() >= end:
                return False
            self.conn.pump(0.05)
        return True

    def _marker_on(self) -> bool:
        """The excitation marker's newest sample shows a maneuver running."""
        if "excitation_id" not in self.tel.profile.sources:
            return False
        marker = self.tel.series("excitation_id").values
        return bool(marker.size) and float(marker[-1]) != 0.0
