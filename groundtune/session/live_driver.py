"""The live driver: the session machine's commands as MAVLink traffic, telemetry as its events.

:class:`LiveDriver` turns the session machine's commands into MAVLink traffic (verified
PARAM_SET, the onboard excitation command or ground-streamed stick) and the vehicle's telemetry
into events (windows ready, estimates ready, confirmations, link loss, a restarted vehicle).
Time is the vehicle's clock, read from the telemetry. Every event goes to the journal as it
happens; identifications go to the Rerun sink. It holds the loop, the link and restart checks
and the gain writes; its roles live beside it: :mod:`groundtune.session.live_excitation`
(starting and ending maneuvers) and :mod:`groundtune.session.live_identify` (estimates, the live
poles). :mod:`groundtune.session.app` sets a run up around it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from groundtune.core import excitation as exc
from groundtune.core.tuner import ManeuverPlan, Stop
from groundtune.errors import GroundtuneError, LinkError, LinkLost, ParamTimeout
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.link.telemetry import Telemetry
from groundtune.protocol import session as ses
from groundtune.session.autopilot_link import AutopilotLink
from groundtune.session.journal import JournalWriter
from groundtune.session.link_patience import (
    ClockGap,
    RebootDetector,
    catch_up,
    echoed_value,
    patiently,
)
from groundtune.session.live_excitation import MAV_CMD_USER_1, ExcitationHandling
from groundtune.session.live_identify import IdentificationHandling
from groundtune.session.scenario import Scenario
from groundtune.session.write_guard import write_refusal

__all__ = ["LiveDriver", "Progress"]

Progress = Callable[[str], None]


class LiveDriver(ExcitationHandling, IdentificationHandling):
    """Executes session commands over a live link and feeds back the events."""

    autopilot: AutopilotLink | None = None  # ArduPilot/PX4 link (set in __init__)

    def __init__(self, conn: Connection, params: ParamIO, tel: Telemetry, session: ses.Session,
                 journal: JournalWriter, scenario: Scenario, *, sink: Any = None,
                 progress: Progress = print, autopilot: AutopilotLink | None = None,
                 speedup: float = 1.0) -> None:
        self.conn, self.params, self.tel, self.session = conn, params, tel, session
        self.autopilot = autopilot  # ArduPilot/PX4: modes, RC override, condition, attitude ES
        self.journal, self.scenario, self.sink, self.say = journal, scenario, sink, progress
        self._queue: list[ses.Command] = []
        self._wait_until: float | None = None
        self._exciting: tuple[int, float, ses.ExcitationPlan] | None = None
        self._streaming: tuple[exc.ExcitationSignal, float] | None = None
        self._roles: dict[int, str] = {}
        self._acks: list[Any] = []
        self._ack_times: list[float] = []  # vehicle time when each ack was read
        self._ack_time_s: float | None = None
        self._link_lost = False
        self._reboot = RebootDetector()
        # the link timeout in the vehicle's clock: silence seen after a stall of this station
        self._clock_gap = ClockGap(conn.link_timeout_s, speedup)
        self._next_live = -math.inf
        self._live_logged: set[int] = set()  # maneuvers with a live estimate in the sink
        self._outcome: ses.Outcome | None = None
        conn.add_listener(self._on_message)

    # -- the loop ---------------------------------------------------------------------------
    def now(self) -> float:
        """Vehicle time [s] of the newest telemetry (0 before any)."""
        return float(self.tel.latest_time_s or 0.0)

    def run(self, first: ses.Event) -> ses.Outcome:
        """Feed ``first`` (Start or Resume) and run until the machine finishes."""
        self.feed(first)
        interrupted = failed = False
        while self._outcome is None:
            try:
                self._turn()
            except KeyboardInterrupt:
                if interrupted:
                    raise
                interrupted = True
                self.say("interrupted: restoring the pre-session gains (Ctrl-C again to quit)")
                self.feed(ses.OperatorAbort(self.now(), "Ctrl-C"))
            except (GroundtuneError, OSError) as err:  # restore first, raise only if that fails
                if failed:
                    raise
                failed = True
                self.say(f"error: {err}; restoring the pre-session gains")
                self.feed(ses.OperatorAbort(self.now(), f"ground station error: "
                                            f"{type(err).__name__}: {err}"))
        return self._outcome

    def _turn(self) -> None:
        while self._queue and self._outcome is None:
            self._execute(self._queue.pop(0))
        if self._outcome is not None:
            return
        self._pump_streaming(0.01)
        self._check_link()
        self._check_reboot()
        self._poll_excitation()
        now, deadline = self.now(), self.session.next_deadline()
        due = [t for t in (self._wait_until, deadline) if t is not None]
        if due and now >= min(due):
            self._wait_until = None
            self.feed(ses.Tick(now, wall_s=time.monotonic()))

    def feed(self, event: ses.Event) -> None:
        """Hand one event to the machine, journal it, queue its commands."""
        commands = self.session.handle(event)
        self.journal.record(event, commands, self.session.state)
        self._queue.extend(commands)

    def _check_link(self) -> None:
        if self._link_lost:
            return
        gap = self._clock_gap.gap
        if gap is not None:
            self._lost(LinkLost(f"the vehicle's clock jumped from {gap[0]:.1f} s to {gap[1]:.1f} s "
                                f"between two messages: silent for the link timeout "
                                f"({self.conn.link_timeout_s:g} s) or longer while this ground "
                                "station was behind"))
            return
        try:
            self.conn.check_link()
        except LinkLost as err:
            self._lost(err)

    def _lost(self, err: LinkLost) -> None:
        self._link_lost = True
        self.say(f"link lost: {err}")
        self.feed(ses.LinkLost(self.now()))

    def _check_reboot(self) -> None:
        why = self._reboot.reason
        if why is not None and not self._reboot.reported and self._clock_came_back():
            self._reboot = RebootDetector(self._reboot.drop_s, self._reboot.run)
            self._reboot.newest_s = self.now()  # late packets (a delaying link), not a restart
            return
        if why is not None and not self._reboot.reported:
            self._reboot.reported = True
            self.say(f"vehicle restarted: {why}")
            self.feed(ses.OperatorAbort(self.now(), f"vehicle restarted ({why}): its gains may "
                                        "have been reset"))

    def _clock_came_back(self, wait_s: float = 0.6) -> bool:
        """After a suspected restart, whether the vehicle's boot clock shows again at the newest
        time seen within ``wait_s`` wall seconds: a link that delays packets unevenly (at a
        sped-up clock a 0.3-s delay is seconds of vehicle time) makes a run of late packets
        look like a clock that went back; a restarted vehicle's clock stays behind."""
        newest, drop = self._reboot.newest_s, self._reboot.drop_s
        seen: list[float] = []

        def watch(msg: Any) -> None:
            t_ms = getattr(msg, "time_boot_ms", None)
            if t_ms is not None and msg.get_srcSystem() == self.conn.target_system:
                seen.append(float(t_ms) / 1000.0)

        self.conn.add_listener(watch)
        try:
            self.conn.pump(wait_s)
        finally:
            self.conn.remove_listener(watch)
        return any(t >= newest - drop for t in seen)

    # -- commands ---------------------------------------------------------------------------
    def _execute(self, cmd: ses.Command) -> None:
        handler = _HANDLERS.get(type(cmd))
        if handler is not None:
            handler(self, cmd)

    def _write(self, cmd: ses.WriteGains | ses.RevertGains) -> None:
        # A revert keeps trying (the link may come back) for the session's revert time.
        budget = self.session.config.revert_timeout_s if isinstance(cmd, ses.RevertGains) else 0.0
        deadline = time.monotonic() + budget
        refusal = write_refusal(cmd, self.scenario, self.session.backup)
        if refusal is not None:
            self.say(f"  write refused by the ground station: {refusal[1]}")
            self.feed(ses.ParamFailed(self.now(), *refusal))
            return
        catch_up(self.conn)  # the echo then comes behind fresh telemetry, not a backlog
        for name, value in cmd.values:
            try:
                echoed = self._write_one(name, value, deadline)
            except LinkLost as err:
                if isinstance(cmd, ses.WriteGains) and not self._link_lost:
                    self._lost(err)  # the session restores once the link is back
                    return
                self.feed(ses.ParamFailed(self.now(), name, str(err)))
                return
            except (GroundtuneError, OSError) as err:
                self.feed(ses.ParamFailed(self.now(), name, str(err)))
                return
            self.feed(ses.ParamConfirmed(self.now(), name, echoed))
        if self.sink is not None and isinstance(cmd, ses.WriteGains):
            names, values = zip(*cmd.values, strict=True)
            self.sink.log_gains(cmd.maneuver + 1, names, values, t_s=self.now())

    def _write_one(self, name: str, value: float, deadline: float) -> float:
        stale = 0
        while True:
            try:
                echoed = patiently(self.conn, lambda: self.params.write(name, value),
                                   lambda: echoed_value(self.params, name, value))
                # an echo of a write interrupted earlier (Ctrl-C mid-write) is not this one's
                if math.isclose(echoed, value, rel_tol=1e-4, abs_tol=1e-6) or stale >= 3:
                    return echoed
                stale += 1
                self.say(f"  {name}: echo {echoed:g} is not {value:g} (a stale write); again")
            except (ParamTimeout, LinkError) as err:
                if time.monotonic() >= deadline:
                    raise
                self.say(f"  {name}: not confirmed yet ({err}); retrying")
                self.conn.pump(0.5)

    def _revert(self, cmd: ses.RevertGains) -> None:
        self.say(f"restoring pre-session gains ({cmd.reason})")
        self._exciting = self._streaming = None
        if self.autopilot is not None:
            self.autopilot.release(self.now())
        self._write(cmd)

    def _wait(self, cmd: ses.Wait) -> None:
        self._wait_until = cmd.until_s

    def _decided(self, cmd: ses.Decided) -> None:
        d = cmd.decision
        if isinstance(d, Stop):
            self.say(f"stop: {d.message}")
        elif isinstance(d, ManeuverPlan) and d.role == "update":
            gains = ", ".join(f"{g:+.4f}" for g in d.gains)
            self.say(f"gain update: [{gains}]")

    def _rejected(self, cmd: ses.Rejected) -> None:
        self.say(f"  estimate of maneuver {cmd.maneuver + 1} rejected: {'; '.join(cmd.reasons)}")

    def _refused(self, cmd: ses.Refused) -> None:
        self.say(f"  update refused by safety: {'; '.join(cmd.reasons)}")

    def _finish(self, cmd: ses.Finish) -> None:
        self._outcome = cmd.outcome

    # -- telemetry-driven events --------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        if msg.get_type() == "COMMAND_ACK" and int(msg.command) == MAV_CMD_USER_1:
            self._acks.append(msg)
            self._ack_times.append(self.now())
        if msg.get_srcSystem() == self.conn.target_system:
            self._reboot.feed(msg)
            self._clock_gap.feed(msg)


_HANDLERS: dict[type, Callable[[LiveDriver, Any], None]] = {
    ses.WriteGains: LiveDriver._write,
    ses.RevertGains: LiveDriver._revert,
    ses.Wait: LiveDriver._wait,
    ses.StartExcitation: LiveDriver._start_excitation,
    ses.Identify: LiveDriver._identify,
    ses.Decided: LiveDriver._decided,
    ses.Rejected: LiveDriver._rejected,
    ses.Refused: LiveDriver._refused,
    ses.Finish: LiveDriver._finish,
}
