"""Wires a live MAVLink vehicle to the tuning session: link -> core -> protocol.

:class:`LiveDriver` turns the session machine's commands into MAVLink traffic (verified
PARAM_SET, the onboard excitation command or ground-streamed stick) and the vehicle's telemetry
into events (windows ready, estimates ready, confirmations, link loss). Time is the vehicle's
clock, read from the telemetry. Every event goes to the journal as it happens; identifications go
to the Rerun sink. :func:`run_tune` sets it all up (built-in SITL or ``--connect``) and returns
the final summary.

The driver's roles live beside it: :mod:`groundtune.session.live_excitation` (starting and
ending maneuvers) and :mod:`groundtune.session.live_identify` (estimates, the live poles).
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundtune.core import excitation as exc
from groundtune.core.tuner import ManeuverPlan, Stop
from groundtune.errors import GroundtuneError, LinkError, LinkLost, NoVehicle, ParamTimeout
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.protocol import session as ses
from groundtune.session.autopilot_link import AUTOPILOTS, AutopilotLink
from groundtune.session.builtin_sitl import BuiltinSitl, ReadReporter
from groundtune.session.journal import (
    JournalWriter,
    config_from_header,
    journal_header,
    read_journal,
    rebuild_session,
)
from groundtune.session.link_health import (
    check_link_budget,
    start_telemetry,
)
from groundtune.session.link_patience import (
    ClockGap,
    RebootDetector,
    backlog,
    catch_up,
    echoed_value,
    patiently,
    read_patiently,
)
from groundtune.session.live_excitation import MAV_CMD_USER_1, ExcitationHandling
from groundtune.session.live_identify import IdentificationHandling
from groundtune.session.scenario import Scenario
from groundtune.session.summary import SessionSummary, summarize
from groundtune.session.write_guard import write_refusal

__all__ = ["TuneOptions", "LiveDriver", "run_tune", "write_refusal", "RebootDetector",
           "catch_up", "backlog", "patiently"]

Progress = Callable[[str], None]
PARAM_TRIES = 10  # PARAM_SET / PARAM_REQUEST_READ sent this often, 1 s apart (ParamIO's default 4)
LINK_TIMEOUT_S = 5.0  # vehicle silence taken as link loss: a 3-s radio dropout is not one


@dataclass(frozen=True)
class TuneOptions:
    """One ``groundtune tune`` run.

    Attributes
    ----------
    scenario, scenario_path : the validated scenario and its file (the SITL reads it too).
    connect : pymavlink URL of the vehicle; None starts the built-in SITL.
    out_dir : where the journal, the tlog and the .rrd go.
    speedup : vehicle seconds per wall second: the built-in SITL's clock, or with ``connect``
        the vehicle's (1 for a real one; a SITL run faster than real time).
    seed : built-in SITL noise seed.
    keep : keep the session's gains on abort instead of restoring the pre-session ones.
    resume : journal of an interrupted session to continue.
    signing_key : MAVLink 2 signing key file.
    rrd, view, serve : Rerun recording path (None: none), spawn the viewer, serve the web viewer.
    """

    scenario: Scenario
    scenario_path: Path
    connect: str | None = None
    out_dir: Path = Path("runs")
    speedup: float = 20.0
    seed: int = 1
    keep: bool = False
    resume: Path | None = None
    signing_key: Path | None = None
    rrd: Path | None = None
    view: bool = False
    serve: bool = False
    link_timeout_s: float = LINK_TIMEOUT_S
    link_budget_bps: float | None = None  # None: the profile's default, else all its streams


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


# -- setting up a run -------------------------------------------------------------------------


def _open_sink(opts: TuneOptions, run_dir: Path) -> Any:
    if opts.rrd is None and not (opts.view or opts.serve):
        return None
    from groundtune.viz.rerun_sink import RerunSink, SinkLayout

    sc = opts.scenario
    target = None
    if len(sc.metrics) == 2:
        target = (sc.metrics[0].target, sc.metrics[1].target, sc.metrics[0].threshold)
    sink = RerunSink(SinkLayout(gain_names=sc.gain_names, target=target))
    sink.open("groundtune", rrd_path=opts.rrd, spawn_viewer=opts.view, serve_web=opts.serve)
    if target is not None:
        sink.log_targets(*target)
    return sink


def _session(opts: TuneOptions, run_dir: Path) -> tuple[ses.Session, JournalWriter, Path, bool]:
    if opts.resume is not None:
        journal = read_journal(opts.resume)
        config = config_from_header(journal.header, keep=opts.keep)
        session = rebuild_session(journal.events, config)
        return session, JournalWriter(opts.resume, append=True), opts.resume, True
    path = run_dir / "journal.jsonl"
    header = journal_header(opts.scenario, keep=opts.keep, mode="live", seed=opts.seed,
                            connect=opts.connect or "builtin-sitl")
    config = opts.scenario.session_config(keep=opts.keep, mode="live")
    return ses.Session(config), JournalWriter(path, header), path, False


def _drive(opts: TuneOptions, url: str, run_dir: Path, progress: Progress) -> SessionSummary:
    profile = load_profile(str(opts.scenario.vehicle.get("profile", "sitl")))
    session, journal, jpath, resumed = _session(opts, run_dir)
    sink = _open_sink(opts, run_dir)  # before the link: telemetry would queue while it opens
    try:
        conn = Connection(url, tlog=run_dir / "flight.tlog", signing_key=opts.signing_key,
                          link_timeout_s=opts.link_timeout_s)
    except BaseException:
        if sink is not None:
            sink.close()
        raise
    if opts.connect is None:
        conn.add_listener(ReadReporter(conn))  # the built-in SITL waits for what we read
    autopilot: AutopilotLink | None = None
    try:
        vehicle = conn.wait_vehicle(timeout_s=15.0)
        catch_up(conn)
        progress(f"vehicle {vehicle.system_id}/{vehicle.component_id} on {url}; "
                 f"journal {jpath}")
        params = ParamIO(conn, profile.param_encoding, tries=PARAM_TRIES, link_guard=True)
        calibration = patiently(conn, lambda: params.read_calibration(
            profile.calibration_params()), lambda: None)
        tel = Telemetry(profile, calibration, system_id=vehicle.system_id)
        conn.add_listener(tel.feed)
        start_telemetry(conn, profile, opts.scenario, progress, journal,
                        budget_bps=opts.link_budget_bps, signed=opts.signing_key is not None,
                        speedup=opts.speedup)
        conn.pump(0.5)
        if profile.autopilot in AUTOPILOTS:
            autopilot = AutopilotLink(conn, params, tel, opts.scenario, progress)
            autopilot.prepare()
        gains = tuple((n, read_patiently(conn, params, n)) for n in opts.scenario.gain_names)
        driver = LiveDriver(conn, params, tel, session, journal, opts.scenario, sink=sink,
                            progress=progress, autopilot=autopilot, speedup=opts.speedup)
        first: ses.Event = (ses.Resume(driver.now(), gains) if resumed
                            else ses.Start(driver.now(), gains))
        outcome = driver.run(first)
        return summarize(outcome, session.tuner_state, opts.scenario.tuner_config())
    finally:
        if autopilot is not None:
            autopilot.restore()
        journal.close()
        if sink is not None:
            sink.close()
        conn.close()


def run_tune(opts: TuneOptions, progress: Progress = print) -> SessionSummary:
    """Run one tuning session (against the built-in SITL when ``opts.connect`` is None)."""
    run_dir = opts.out_dir if opts.resume is None else opts.resume.parent
    check_link_budget(load_profile(str(opts.scenario.vehicle.get("profile", "sitl"))),
                      opts.scenario, opts.link_budget_bps, speedup=opts.speedup,
                      signed=opts.signing_key is not None)  # refused: no run folder
    fresh = opts.resume is None and not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        if opts.connect is not None:
            return _drive(opts, opts.connect, run_dir, progress)
        progress(f"starting the built-in SITL ({opts.scenario.name}, {opts.speedup:g}x real time, "
                 "waiting for this ground station when it falls behind)")
        try:
            with BuiltinSitl(opts.scenario_path, speedup=opts.speedup, seed=opts.seed,
                             signing_key=opts.signing_key, log_path=run_dir / "sitl.log") as sitl:
                summary = _drive(opts, sitl.url, run_dir, progress)
            if (note := sitl.pacing_note()) is not None:
                progress(note)
            return summary
        except OSError as err:
            raise LinkError(f"built-in SITL: {err}") from err
    except NoVehicle:
        if fresh:  # nothing was flown: leave no run folder (journal, tlog, .rrd) behind
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
