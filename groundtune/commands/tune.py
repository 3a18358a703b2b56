"""``groundtune tune``: fly the Learn-to-Fly tuning session against a vehicle.

With no arguments it starts the built-in SITL on the paper scenario, tunes it, stops the SITL
and prints the result. ``--connect URL`` flies any MAVLink vehicle instead.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path
from typing import Any

from groundtune.errors import DataError, ScenarioError
from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.scenario import (
    SCENARIO_DIR,
    TUNE_SCENARIO,
    load_scenario,
    resolve_scenario_path,
)
from groundtune.session.summary import format_summary, summary_json

__all__ = ["register", "run", "BUILTIN_SPEEDUP"]

BUILTIN_SPEEDUP = 20.0  # the built-in SITL's clock without --speedup [x real time]


def register(subparsers: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "tune", help="tune the gains in flight (default: built-in SITL, the paper's case with "
        f"the product's configuration, scenarios/{TUNE_SCENARIO}.toml)",
        description="Fly the Learn-to-Fly procedure: identify the closed-loop LOES per "
        "maneuver, perturb each gain, take Gauss-Newton steps until the metrics are within the "
        "threshold. Without --connect, a built-in SITL of the Ultra Stick 120 is started.")
    p.add_argument("--scenario", type=Path, default=SCENARIO_DIR / f"{TUNE_SCENARIO}.toml",
                   help=f"scenario TOML, or a shipped scenario's name (default: {TUNE_SCENARIO}:"
                   " model-based strategy, frequency-response identifier, sign-paired maneuvers;"
                   " Grauer's exact procedure: paper_baseline)")
    p.add_argument("--connect", metavar="URL", default=None,
                   help="vehicle link, pymavlink syntax (udpin:127.0.0.1:14550, tcp:host:port, "
                   "/dev/ttyUSB0); default: start the built-in SITL")
    p.add_argument("--speedup", type=float, default=None,
                   help=f"built-in SITL clock, x real time (default {BUILTIN_SPEEDUP:g}); with "
                   "--connect, the "
                   "vehicle's clock (default 1: a real vehicle; a SITL run faster), which the "
                   "link budget and the late-sample check count with")
    p.add_argument("--seed", type=int, default=None,
                   help="built-in SITL noise seed (default: the scenario's seeds.sim)")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory for journal, tlog and .rrd (default runs/<UTC time>)")
    p.add_argument("--keep", action="store_true",
                   help="on abort keep the session's gains instead of restoring the old ones")
    p.add_argument("--resume", type=Path, metavar="JOURNAL", default=None,
                   help="continue a killed or aborted session (link lost, Ctrl-C, timeout) "
                        "from its journal: the maneuver in progress is flown again, completed "
                        "ones are not")
    p.add_argument("--signing-key", type=Path, default=None,
                   help="MAVLink 2 signing key file (must not be readable by others)")
    p.add_argument("--rrd", type=Path, default=None,
                   help="Rerun recording (default: session.rrd in the run directory)")
    p.add_argument("--no-rrd", action="store_true", help="do not write a Rerun recording")
    p.add_argument("--view", action="store_true", help="spawn the Rerun viewer")
    p.add_argument("--serve", action="store_true",
                   help="serve the Rerun web viewer on 127.0.0.1")
    p.add_argument("--link-budget", type=float, metavar="BPS", default=None,
                   help="telemetry bandwidth [bit/s] (e.g. 40000 for a 57600-baud radio): "
                   "request only the messages the identification needs, at the lowest rates "
                   "that serve the band, the others off; refused when it cannot carry them "
                   "(default: the profile's link_budget_bps, else the profile's streams)")
    p.add_argument("--report-reads", action="store_true",
                   help="with --connect to a SITL served with `sitl_bridge serve "
                   "--wait-for-reader`: report what has been read, so that its clock never runs "
                   "ahead of this ground station (a loaded machine, a slow router between); "
                   "always on for the built-in SITL")
    p.add_argument("--json", action="store_true", help="print the final report as JSON")
    p.set_defaults(func=run)
    return p


def _options(args: argparse.Namespace) -> TuneOptions:
    scenario_path = resolve_scenario_path(args.scenario)
    if args.resume is not None:
        check_resumable(args.resume, args.connect)
    speedup = args.speedup if args.speedup is not None else (
        BUILTIN_SPEEDUP if args.connect is None else 1.0)
    if speedup <= 0:
        raise ScenarioError(f"--speedup must be positive, got {speedup!r}")
    scenario = load_scenario(scenario_path)
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    out = args.out if args.out is not None else Path("runs") / stamp
    rrd = None if args.no_rrd else (args.rrd if args.rrd is not None else out / "session.rrd")
    if args.resume is not None and args.rrd is None and not args.no_rrd:
        rrd = args.resume.parent / "session-resumed.rrd"
    seed = args.seed if args.seed is not None else int(scenario.seeds.get("sim", 1))
    return TuneOptions(scenario=scenario, scenario_path=scenario_path, connect=args.connect,
                       out_dir=out, speedup=speedup, seed=seed, keep=args.keep,
                       resume=args.resume, signing_key=args.signing_key, rrd=rrd,
                       view=args.view, serve=args.serve, link_budget_bps=args.link_budget,
                       report_reads=args.report_reads)


def check_resumable(journal_path: Path, connect: str | None) -> None:
    """Refuse to resume a journal that never reached a vehicle, or on another kind of link.

    Raises
    ------
    DataError
        The journal is unusable, has no session start (no vehicle was ever reached), or was
        flown on a vehicle (``--connect``) while this run would start the built-in SITL, or the
        other way round.
    """
    from groundtune.commands.report import load_journal
    from groundtune.protocol import session as ses

    journal = load_journal(journal_path)
    if not any(isinstance(e, ses.Start) for e in journal.events):
        raise DataError(f"journal {str(journal_path)!r} has no session start (no vehicle was "
                        "ever reached): nothing to resume; start a new session instead")
    flown_on = str(journal.header.get("options", {}).get("connect", "builtin-sitl"))
    if (flown_on == "builtin-sitl") != (connect is None):
        where = "the built-in SITL" if flown_on == "builtin-sitl" else f"--connect {flown_on}"
        now = "the built-in SITL" if connect is None else f"--connect {connect}"
        raise DataError(f"journal {str(journal_path)!r} was flown on {where}; resuming it on "
                        f"{now} would continue the session on another vehicle (give the same "
                        "kind of link)")


def run(args: argparse.Namespace) -> int:
    opts = _options(args)

    def progress(line: str) -> None:
        print(line, file=sys.stderr if args.json else sys.stdout, flush=True)

    summary = run_tune(opts, progress)
    if args.json:
        print(json.dumps(summary_json(summary), indent=2))
    else:
        print(format_summary(summary))
    return 0 if summary.outcome.converged else 1
