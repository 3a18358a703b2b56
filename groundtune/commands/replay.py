"""``groundtune replay FILE``: identify every maneuver of a recorded flight.

The recording is a MAVLink ``.tlog``, an ArduPilot DataFlash ``.bin`` (pymavlink's DFReader,
profile ``ardupilot_dataflash``) or a PX4 ``.ulg`` (pyulog, profile ``px4_ulog``). Reads the
tlog exactly as the live link delivers messages (damage skipped and counted, with a warning),
extracts the profile's signals on vehicle time, takes the maneuver windows of the session
journal beside the recording, or those given with ``--window T0 T1``, or detects them (onboard
excitation marker, else stick activity), and runs :func:`groundtune.core.identify.identify` on
each accepted window. Prints a table of the delay τ̂, the LOES parameters θ and the metrics γ
with ±2σ, or one JSON document with ``--json``. The identification settings come from one place
(:mod:`groundtune.commands._id_settings`): ``--scenario``, else the journal's scenario, else the
default scenario; with the journal the delay each maneuver held and the trim airspeed are the
session's too, so replaying a session's tlog reproduces the journal's estimates. Replay never
opens a link and never writes anything to a vehicle. With ``--rrd OUT.rrd`` the identified
maneuvers are also logged to a Rerun recording (s-plane poles, signals, θ, τ, γ); the roles and
targets come from the session journal beside the tlog when there is one. ``--view`` also streams
them to a native Rerun viewer; ``--serve`` serves the recording with the web viewer on 127.0.0.1
until Ctrl-C (both write ``FILE.rrd`` beside the tlog unless ``--rrd`` says where).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from groundtune.commands._id_settings import (
    IdentificationSettings,
    add_settings_arguments,
    describe,
    resolve_settings,
    settings_dict,
)
from groundtune.core.identify import Identification, IdentifyOptions, identify
from groundtune.core.maneuvers import Window, WindowResult, explicit_windows
from groundtune.errors import DataError, GroundtuneError
from groundtune.link.profiles import available_profiles, load_profile
from groundtune.link.telemetry import Telemetry, extract_window, find_windows
from groundtune.link.tlog import TlogReader, TlogStats

if TYPE_CHECKING:
    from groundtune.protocol.session_commands import ExcitationPlan

__all__ = ["register", "ManeuverOutcome", "ReplayResult", "replay_tlog", "identify_windows",
           "open_recording", "default_profile", "LOG_KINDS",
           "format_table", "to_json", "log_to_rerun", "replay_with_settings", "journal_windows"]


@dataclass(frozen=True)
class ManeuverOutcome:
    """One window: its checks, and the identification or the reason there is none."""

    window: Window
    extraction: WindowResult
    identification: Identification | None
    error: str | None

    @property
    def ok(self) -> bool:
        return self.identification is not None


@dataclass(frozen=True)
class ReplayResult:
    path: str
    profile: str
    stats: TlogStats
    maneuvers: tuple[ManeuverOutcome, ...]


def identify_windows(
    tel: Telemetry,
    windows: list[Window],
    *,
    options: IdentifyOptions | None = None,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> list[ManeuverOutcome]:
    """Extract and identify each window (the same code path for live and replayed data)."""
    opts = options if options is not None else IdentifyOptions()
    out = []
    for w in windows:
        res = extract_window(tel, w, dt_s=dt_s, v0_m_s=v0_m_s, band_hz=opts.band_hz)
        if res.record is None:
            out.append(ManeuverOutcome(w, res, None, "; ".join(res.reasons)))
            continue
        try:
            ident = identify(res.record, opts)
        except GroundtuneError as err:
            out.append(ManeuverOutcome(w, res, None, f"{type(err).__name__}: {err}"))
            continue
        out.append(ManeuverOutcome(w, res, ident, None))
    return out


#: Recording kinds by file suffix: (reader description, default profile).
LOG_KINDS: dict[str, tuple[str, str]] = {
    ".bin": ("ArduPilot DataFlash log", "ardupilot_dataflash"),
    ".ulg": ("PX4 ULog file", "px4_ulog"),
}


def default_profile(path: str | Path) -> str:
    """The profile a recording of this suffix is read with when none is given."""
    return LOG_KINDS.get(Path(path).suffix.lower(), ("tlog", "sitl"))[1]


def open_recording(path: str | Path, system_id: int = 1) -> Any:
    """A reader of ``path`` by its suffix (.bin DataFlash, .ulg ULog, else tlog): an iterable
    of pymavlink-like messages with a ``stats`` attribute (:class:`TlogStats`)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".bin":
        from groundtune.link.dataflash import DataflashReader

        return DataflashReader(path, system_id)
    if suffix == ".ulg":
        from groundtune.link.ulog import UlogReader

        return UlogReader(path, system_id)
    return TlogReader(path)


def replay_tlog(
    path: str | Path,
    *,
    profile: str | None = None,
    spans: list[tuple[float, float]] | None = None,
    detect: str = "auto",
    options: IdentifyOptions | None = None,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> ReplayResult:
    """Read ``path`` (a tlog, a DataFlash .bin or a ULog .ulg) and identify its maneuvers
    (``spans``: explicit windows [s]); the profile defaults by suffix (:func:`default_profile`)."""
    prof = load_profile(profile if profile is not None else default_profile(path))
    tel = Telemetry(prof)
    reader = open_recording(path, prof.system_id)
    for entry in reader:
        tel.feed(getattr(entry, "msg", entry))
    windows = explicit_windows(spans) if spans else find_windows(tel, detect)
    outcomes = identify_windows(tel, windows, options=options, dt_s=dt_s, v0_m_s=v0_m_s)
    return ReplayResult(str(path), prof.name, reader.stats, tuple(outcomes))


def journal_windows(journal: Path
                    ) -> list[tuple[Window, float | None, float, ExcitationPlan | None]]:
    """The windows the session identified, each with the delay it held, the wall-clock time
    [s, Unix] the session issued the identification at (the journal's ``Identify`` commands, in
    order; the time is that of the journal line, to the millisecond) and the plan the maneuver
    flew (``Identify.excitation``: one signal or a sign pair; None: the scenario's)."""
    import datetime as dt

    from groundtune.protocol import session as ses
    from groundtune.session.journal import decode

    out = []
    for line in Path(journal).read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a truncated last line (read_journal tells the rest)
        if rec.get("kind") != "event":
            continue
        issued = dt.datetime.fromisoformat(rec["wall_utc"]).timestamp()
        for cmd in (decode(c) for c in rec.get("commands", ())):
            if isinstance(cmd, ses.Identify):
                out.append((Window(cmd.start_s, cmd.end_s, label=f"m{cmd.maneuver + 1}",
                                   source="journal"), cmd.tau_s, issued, cmd.excitation))
    return out


def replay_with_settings(
    path: str | Path,
    settings: IdentificationSettings,
    *,
    profile: str | None = None,
    spans: list[tuple[float, float]] | None = None,
    detect: str = "auto",
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> ReplayResult:
    """Identify the maneuvers of ``path`` (a tlog, .bin or .ulg) exactly as the session did.

    With a journal (and no explicit ``spans``): the journal's windows, each with the delay the
    session held for it, at the scenario's trim airspeed, on the live path's extraction
    (:func:`identify_windows`), from the messages the session had received when it identified
    the window (a message of the window that arrived later is in the tlog but was not in the
    session's estimate), so the estimates equal the journal's. Without one: the given or
    detected windows; when the scenario holds the delay, maneuver 1's estimate is held for the
    later ones, as a session would.
    """
    prof = load_profile(profile if profile is not None else default_profile(path))
    tel = Telemetry(prof)
    reader = open_recording(path, prof.system_id)
    v0 = v0_m_s if v0_m_s is not None else settings.v0_m_s
    opts = settings.options
    if settings.journal is not None and not spans and isinstance(reader, TlogReader):
        return _replay_as_flown(path, prof.name, tel, reader, settings, dt_s, v0)
    for entry in reader:
        tel.feed(getattr(entry, "msg", entry))
    found = explicit_windows(spans) if spans else find_windows(tel, detect)
    outcomes: list[ManeuverOutcome] = []
    held: float | None = None
    for window in found:
        tau = opts.tau_s if opts.tau_s is not None else (held if settings.hold_tau else None)
        one = identify_windows(tel, [window], options=replace(opts, tau_s=tau), dt_s=dt_s,
                               v0_m_s=v0)[0]
        if held is None and one.identification is not None:
            held = one.identification.delay.tau_s
        outcomes.append(one)
    return ReplayResult(str(path), prof.name, reader.stats, tuple(outcomes))


_ISSUE_SLACK_S = 0.001  # the journal's wall clock is written to the millisecond


def _replay_as_flown(path: str | Path, profile: str, tel: Telemetry, reader: TlogReader,
                     settings: IdentificationSettings, dt_s: float, v0: float | None
                     ) -> ReplayResult:
    """Each journal window identified from the messages the session had received when it
    identified it (tlog time <= the journal line's), with the delay it held."""
    entries = iter(reader)
    pending = next(entries, None)
    outcomes: list[ManeuverOutcome] = []
    assert settings.journal is not None
    for window, tau, issued, flown in journal_windows(settings.journal):
        while pending is not None and pending.t_unix_s <= issued + _ISSUE_SLACK_S:
            tel.feed(pending.msg)
            pending = next(entries, None)
        held = settings.options.tau_s if settings.options.tau_s is not None else tau
        options = replace(settings.options, tau_s=held)
        if flown is not None:  # one signal, a sign pair or a pre-rolled period, as flown
            options = replace(options, sign_pair_s=flown.sign_pair_s, period_s=flown.period_s,
                              excited_hz=flown.period_lines_hz or options.excited_hz)
        outcomes.extend(identify_windows(tel, [window], options=options, dt_s=dt_s,
                                         v0_m_s=v0))
    for entry in [pending, *entries]:  # the rest, for the stats
        if entry is not None:
            tel.feed(entry.msg)
    return ReplayResult(str(path), profile, reader.stats, tuple(outcomes))


def _delay_text(settings: IdentificationSettings, spans: Any) -> str | None:
    if settings.journal is not None and not spans and settings.options.tau_s is None:
        how = ("fitted with the LOES, search started at the delay the session held"
               if settings.options.method == "frequency_response" else "as the session held it")
        return f"{how}, per maneuver (journal windows)"
    return None


# ---------------------------------------------------------------------------------------------
# Output


def _pm(value: float, sigma: float, digits: int = 4) -> str:
    return f"{value:.{digits}g} ± {2.0 * sigma:.2g}"


def format_table(result: ReplayResult) -> str:
    """Human-readable table: one line per maneuver (τ̂, γ), then θ, each ± 2σ."""
    lines = [f"{result.path}: {len(result.maneuvers)} maneuver(s), profile {result.profile}; "
             "bands are ± 2σ"]
    for m in result.maneuvers:
        w = m.window
        head = f"{w.label or w.source:<8} {w.t0_s:8.2f}-{w.t1_s:8.2f} s"
        ident = m.identification
        if ident is None:
            lines.append(f"{head}  refused: {m.error}")
            continue
        gse = np.sqrt(np.diag(ident.metrics.cov))
        gam = "  ".join(f"{n} = {_pm(v, s)}" for n, v, s in
                        zip(ident.metrics.names, ident.metrics.values, gse, strict=True))
        lines.append(f"{head}  tau = {_pm(ident.delay.tau_s, ident.delay.se_s)} s  {gam}")
        tse = np.sqrt(np.diag(ident.loes.cov))
        lines.append("    theta: " + ", ".join(
            f"{n} = {_pm(v, s)}" for n, v, s in zip(ident.loes.names, ident.loes.theta, tse,
                                                     strict=True)))
    return "\n".join(lines)


def to_json(result: ReplayResult) -> dict[str, Any]:
    st = result.stats
    return {
        "file": result.path,
        "profile": result.profile,
        "tlog": {"messages": st.messages, "corrupt_regions": st.corrupt_regions,
                 "skipped_bytes": st.skipped_bytes, "truncated_tail_bytes":
                 st.truncated_tail_bytes, "time_jumps": st.time_jumps,
                 "unknown_messages": st.unknown_messages},
        "maneuvers": [
            {"label": m.window.label, "source": m.window.source, "t0_s": m.window.t0_s,
             "t1_s": m.window.t1_s, "ok": m.ok, "error": m.error,
             "identification": m.identification.to_dict() if m.identification else None}
            for m in result.maneuvers
        ],
    }


# ---------------------------------------------------------------------------------------------
# Rerun recording (--rrd)

_Span = tuple[int, str, float, float]  # maneuver number, role, t0 [s], t1 [s]


def _journal_context(journal: Path | None) -> tuple[list[_Span], tuple[float, float, float] | None]:
    """Windows with their maneuver number and role, and (zeta, omega_n, threshold), from a
    session journal; nothing when there is no usable journal."""
    if journal is None or not journal.is_file():
        return [], None
    from groundtune.session.history import session_history, zeta_wn_target
    from groundtune.session.journal import read_journal

    try:
        history = session_history(read_journal(journal))
    except (GroundtuneError, KeyError, TypeError, ValueError) as err:
        print(f"groundtune: warning: {journal}: not used for roles ({err})", file=sys.stderr)
        return [], None
    spans = [(w.number, w.role, w.t0_s, w.t1_s) for w in history.windows]
    tgt = zeta_wn_target(history.config)
    return spans, None if tgt is None else (tgt[0], tgt[1], tgt[2])


def _match(window: Window, spans: list[_Span], position: int) -> tuple[int, str]:
    """The journal's (number, role) of the window overlapping most (> half), else (position,
    "baseline")."""
    best, best_overlap = (position, "baseline"), 0.5 * (window.t1_s - window.t0_s)
    for number, role, t0, t1 in spans:
        overlap = min(t1, window.t1_s) - max(t0, window.t0_s)
        if overlap > best_overlap:
            best, best_overlap = (number, role), overlap
    return best


def log_to_rerun(result: ReplayResult, rrd_path: str | Path, journal: Path | None = None,
                 spawn_viewer: bool = False) -> int:
    """Log every identified maneuver of a replay to a Rerun recording; returns how many.

    Roles and maneuver numbers come from ``journal`` (matched by window overlap) when given and
    readable; otherwise the maneuvers are numbered in file order with role "baseline".
    """
    from groundtune.viz.rerun_sink import RerunSink, SinkLayout

    spans, target = _journal_context(journal)
    sink = RerunSink(SinkLayout(target=target))
    sink.open("groundtune-replay", rrd_path=rrd_path, spawn_viewer=spawn_viewer)
    logged = 0
    try:
        if target is not None:
            sink.log_targets(*target)
        for position, m in enumerate(result.maneuvers, start=1):
            if m.identification is None or m.extraction.record is None:
                continue
            number, role = _match(m.window, spans, position)
            sink.log_maneuver(number, role, m.extraction.record, m.identification)
            logged += 1
    finally:
        sink.close()
    return logged


# ---------------------------------------------------------------------------------------------
# Command line


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``replay`` subcommand."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay", help="identify the maneuvers of a recorded flight (.tlog, .bin, .ulg); "
        "never writes",
        description="Replay a .tlog, a DataFlash .bin or a ULog .ulg: detect (or take "
        "--window) maneuvers and identify each: "
        "delay tau, LOES theta and metrics gamma with ±2 sigma. Nothing is sent to a vehicle.")
    p.add_argument("file", metavar="FILE",
                   help="a .tlog, an ArduPilot DataFlash .bin or a PX4 .ulg")
    p.add_argument("--window", type=float, nargs=2, action="append", metavar=("T0", "T1"),
                   help="maneuver window in vehicle time [s] (repeatable; default: detect)")
    p.add_argument("--profile", default=None,
                   help=f"vehicle profile: {', '.join(available_profiles())} or a .toml file "
                   "(default: sitl for a .tlog, ardupilot_dataflash for .bin, px4_ulog for .ulg)")
    p.add_argument("--detect", default="auto", choices=("auto", "markers", "stick"),
                   help="window detection when no --window is given (default auto)")
    add_settings_arguments(p)
    p.add_argument("--dt", type=float, default=0.02, metavar="S",
                   help="resampling step [s] (0.02)")
    p.add_argument("--v0", type=float, default=None, metavar="M_S",
                   help="trim airspeed [m/s] (default: the scenario's, as the session does)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--rrd", type=Path, default=None, metavar="OUT.rrd",
                   help="also log the identified maneuvers to this Rerun recording (roles and "
                   "targets from journal.jsonl beside the tlog, if any)")
    p.add_argument("--view", action="store_true",
                   help="also show the recording in a native Rerun viewer (opens a window)")
    p.add_argument("--serve", action="store_true",
                   help="serve the recording with the Rerun web viewer on 127.0.0.1 until Ctrl-C")
    p.add_argument("--web-port", type=int, default=9090, metavar="PORT",
                   help="web viewer port for --serve (9090; its gRPC port is PORT + 1)")
    p.set_defaults(func=run_replay)
    return p


def run_replay(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if not path.is_file():
        kind = LOG_KINDS.get(path.suffix.lower(), ("tlog", ""))[0]
        raise DataError(f"{kind} {str(path)!r} does not exist")
    settings = resolve_settings(args, path)
    text = describe(settings, _delay_text(settings, args.window))
    result = replay_with_settings(path, settings, profile=args.profile, spans=args.window,
                                  detect=args.detect, dt_s=args.dt, v0_m_s=args.v0)
    if result.stats.messages == 0:
        size = path.stat().st_size
        what = "log record" if path.suffix.lower() in LOG_KINDS else "MAVLink message"
        raise DataError(f"{str(path)!r} holds no {what}: " + (
            "the file is empty" if size == 0 else f"{size} bytes, {result.stats.summary()}"))
    if result.stats.damaged:
        print(f"groundtune: warning: {path}: damaged recording: {result.stats.summary()}",
              file=sys.stderr)
    if not result.maneuvers:
        print(f"groundtune: warning: {path}: no maneuver found", file=sys.stderr)
    view, serve = getattr(args, "view", False), getattr(args, "serve", False)
    rrd = getattr(args, "rrd", None)
    if rrd is None and (view or serve):
        rrd = path.with_suffix(".rrd")
    if rrd is not None:
        n = log_to_rerun(result, rrd, path.parent / "journal.jsonl", spawn_viewer=view)
        print(f"groundtune: {n} maneuver(s) logged to {rrd}", file=sys.stderr)
    if args.json:
        print(json.dumps({"settings": settings_dict(settings, text), **to_json(result)},
                         indent=2))
    else:
        print(text)
        print(format_table(result))
    if serve and rrd is not None:  # serve implies a recording (above)
        _serve_until_interrupted(Path(rrd), args.web_port)
    return 0 if any(m.ok for m in result.maneuvers) else 1


def _serve_until_interrupted(rrd: Path, web_port: int) -> None:
    """Serve ``rrd`` with the Rerun web viewer on 127.0.0.1 until Ctrl-C (or SIGTERM)."""
    import signal
    import time
    from urllib.parse import quote

    from groundtune.viz.rerun_sink import start_web_server, stop_web_server

    proc = start_web_server(web_port + 1, web_port, rrd_path=rrd)
    proxy = quote(f"rerun+http://127.0.0.1:{web_port + 1}/proxy", safe="")
    print(f"groundtune: serving {rrd} at http://127.0.0.1:{web_port}/?url={proxy} "
          "(Ctrl-C to stop)", file=sys.stderr, flush=True)
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        while proc.poll() is None:
            time.sleep(0.2)
        print(f"groundtune: the web viewer server exited ({proc.returncode})", file=sys.stderr)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop_web_server(proc)
