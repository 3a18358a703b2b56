"""Sets up and runs one live tuning session (``groundtune tune``): link -> core -> protocol.

:func:`run_tune` starts the built-in SITL (or takes ``--connect``), opens the link, the journal
(new, or the one resumed) and the Rerun sink, reads the vehicle's gains and hands the session to
the live driver, :class:`~groundtune.session.live_driver.LiveDriver` (re-exported here), which
turns the machine's commands into MAVLink traffic and the telemetry into events; it returns the
final summary. :class:`TuneOptions` is one run's options.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundtune.errors import LinkError, NoVehicle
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
    RebootDetector,
    backlog,
    catch_up,
    patiently,
    read_patiently,
)
from groundtune.session.live_driver import LiveDriver, Progress
from groundtune.session.scenario import Scenario
from groundtune.session.summary import SessionSummary, summarize
from groundtune.session.write_guard import write_refusal

__all__ = ["TuneOptions", "LiveDriver", "run_tune", "write_refusal", "RebootDetector",
           "catch_up", "backlog", "patiently"]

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
    report_reads : with ``connect``, send the read reports the built-in SITL always gets (a SITL
        served with ``sitl_bridge serve --wait-for-reader`` then never runs ahead of what this
        ground station has read; a real vehicle ignores them).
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
    report_reads: bool = False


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
    if opts.connect is None or opts.report_reads:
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
