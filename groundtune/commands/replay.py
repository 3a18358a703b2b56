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

The reading and identification are :mod:`groundtune.commands._replay_identify`, the table, JSON
and Rerun output :mod:`groundtune.commands._replay_output`; their public names are importable
from here too.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from groundtune.commands._id_settings import (
    IdentificationSettings,
    add_settings_arguments,
    describe,
    resolve_settings,
    settings_dict,
)
from groundtune.commands._replay_identify import (
    LOG_KINDS,
    ManeuverOutcome,
    ReplayResult,
    default_profile,
    identify_windows,
    journal_windows,
    open_recording,
    replay_tlog,
    replay_with_settings,
)
from groundtune.commands._replay_output import (
    format_table,
    log_to_rerun,
    serve_until_interrupted,
    to_json,
)
from groundtune.errors import DataError
from groundtune.link.profiles import available_profiles

__all__ = ["register", "ManeuverOutcome", "ReplayResult", "replay_tlog", "identify_windows",
           "open_recording", "default_profile", "LOG_KINDS",
           "format_table", "to_json", "log_to_rerun", "replay_with_settings", "journal_windows"]


def _delay_text(settings: IdentificationSettings, spans: Any) -> str | None:
    if settings.journal is not None and not spans and settings.options.tau_s is None:
        how = ("fitted with the LOES, search started at the delay the session held"
               if settings.options.method == "frequency_response" else "as the session held it")
        return f"{how}, per maneuver (journal windows)"
    return None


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
        serve_until_interrupted(Path(rrd), args.web_port)
    return 0 if any(m.ok for m in result.maneuvers) else 1
