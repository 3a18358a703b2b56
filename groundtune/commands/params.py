"""``groundtune params export|apply``: gains as QGroundControl / Mission Planner parameter files.

- ``export --journal J``: the final gains of a finished session (the tuner's stop decision).
- ``export --connect URL``: the vehicle's current values of the scenario's gains.
- ``apply FILE --connect URL``: writes the file's values, each verified by its PARAM_VALUE echo,
  behind the tuner's own guard (:func:`groundtune.session.write_guard.write_refusal`): only the
  scenario's gains, each finite and within the scenario's bounds. Every line is checked before
  the first write, so a file with one bad line writes nothing. ``--dry-run`` checks and shows
  the changes without writing.

Exit status: 0 done, 2 bad input or refused (nothing written), 3 a write was not confirmed
(the values confirmed so far are listed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from groundtune.errors import DataError, GroundtuneError, ScenarioError
from groundtune.link.param_files import (
    FORMATS,
    format_for_path,
    format_param_file,
    read_param_file,
)
from groundtune.protocol import session as ses
from groundtune.session.scenario import SCENARIO_DIR, Scenario, load_scenario, scenario_from_dict

__all__ = ["register", "run_export", "run_apply", "journal_final_gains"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``params`` with its ``export`` and ``apply`` subcommands."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "params", help="export gains to / apply gains from .params (QGC) and .param (MP) files",
        description="Parameter files of the scenario's gains: QGroundControl's tab-separated "
        ".params and Mission Planner's NAME,VALUE .param, both read and written.")
    sub = p.add_subparsers(dest="params_command", metavar="ACTION", required=True)
    ex = sub.add_parser("export", help="write a journal's final gains or the vehicle's values")
    src = ex.add_mutually_exclusive_group(required=True)
    src.add_argument("--journal", type=Path, help="a session journal: its final gains")
    src.add_argument("--connect", metavar="URL", help="a vehicle: its current values")
    ex.add_argument("--scenario", default=str(SCENARIO_DIR / "paper_baseline.toml"),
                    help="with --connect: the scenario whose gains are read (paper_baseline)")
    ex.add_argument("--out", "-o", type=Path, default=None,
                    help="file to write (default: standard output)")
    ex.add_argument("--format", choices=FORMATS, default=None,
                    help="qgc (tab-separated) or mp (NAME,VALUE); default from --out's suffix, "
                    "else qgc")
    ex.set_defaults(func=run_export)
    ap = sub.add_parser("apply", help="write a parameter file's gains, verified and guarded")
    ap.add_argument("file", type=Path, metavar="FILE", help=".params (QGC) or .param (MP)")
    ap.add_argument("--connect", metavar="URL", default=None,
                    help="the vehicle (required unless --dry-run)")
    ap.add_argument("--scenario", default=str(SCENARIO_DIR / "paper_baseline.toml"),
                    help="the scenario whose gains and bounds guard the writes (paper_baseline)")
    ap.add_argument("--dry-run", action="store_true",
                    help="check the file (and show current -> new with --connect); write nothing")
    for q in (ex, ap):
        q.add_argument("--signing-key", type=Path, default=None, help="MAVLink 2 signing key")
        q.add_argument("--timeout", type=float, default=10.0,
                       help="seconds to wait for the vehicle's heartbeat (10)")
    ap.set_defaults(func=run_apply)
    return p


# -- export -----------------------------------------------------------------------------------
def journal_final_gains(path: Path) -> tuple[Scenario, dict[str, float]]:
    """The scenario of a journal and its session's final gains (the tuner's stop decision).

    Raises
    ------
    DataError
        The journal is unusable, or its session has no final gains (it did not reach a stop).
    """
    from groundtune.commands.report import load_journal
    from groundtune.session.journal import config_from_header, rebuild_session

    journal = load_journal(path)
    raw = journal.header.get("scenario", {}).get("raw")
    scenario = scenario_from_dict(raw, source=f"{path} header")
    session = rebuild_session(journal.events, config_from_header(journal.header))
    outcome = session.outcome
    stop = outcome.stop if outcome is not None else None
    if stop is None:
        state = outcome.state if outcome is not None else session.state
        raise DataError(f"journal {str(path)!r} has no final gains: the session ended "
                        f"{state!r} before the tuner's stop decision; export the vehicle's "
                        "current values with --connect instead")
    return scenario, dict(zip(scenario.gain_names, map(float, stop.gains), strict=True))


def _vehicle_values(args: argparse.Namespace, scenario: Scenario) -> tuple[dict[str, float],
                                                                             dict[str, int]]:
    with _Vehicle(args, scenario) as vehicle:
        entries = {n: vehicle.params.read_entry(n) for n in scenario.gain_names}
        return ({n: e.value for n, e in entries.items()},
                {n: e.param_type for n, e in entries.items()})


def run_export(args: argparse.Namespace) -> int:
    """``params export``: print or write the parameter file."""
    fmt = args.format or (format_for_path(args.out) if args.out is not None else "qgc")
    types: dict[str, int] = {}
    if args.journal is not None:
        scenario, values = journal_final_gains(args.journal)
        comment = f"groundtune: final gains of {args.journal} (scenario {scenario.name})"
    else:
        scenario = load_scenario(args.scenario)
        values, types = _vehicle_values(args, scenario)
        comment = f"groundtune: current values on {args.connect} (scenario {scenario.name})"
    text = format_param_file(values, fmt, types=types, comment=comment)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {len(values)} parameters to {args.out} ({fmt})", file=sys.stderr)
    return 0


# -- apply ------------------------------------------------------------------------------------
def checked_values(path: Path, scenario: Scenario) -> dict[str, float]:
    """The file's values once every one passed the tuner's write guard.

    Raises
    ------
    DataError
        A malformed file or a non-number (names the file and line).
    ScenarioError
        A name that is not one of the scenario's gains, or a value outside its bounds.
    """
    from groundtune.session.write_guard import write_refusal

    values = read_param_file(path).values
    refusal = write_refusal(ses.WriteGains(tuple(values.items()), -1), scenario, ())
    if refusal is not None:
        raise ScenarioError(f"{path}: {refusal[1]}; nothing was written")
    return values


def run_apply(args: argparse.Namespace) -> int:
    """``params apply``: check everything, then write each value and verify its echo."""
    scenario = load_scenario(args.scenario)
    values = checked_values(args.file, scenario)
    if args.connect is None:
        if not args.dry_run:
            raise ScenarioError("params apply needs --connect URL (or --dry-run to check the "
                                "file only)")
        for name, value in values.items():
            print(f"{name} = {value!r} (within the bounds of {scenario.name}; dry run)")
        return 0
    with _Vehicle(args, scenario) as vehicle:
        current = {n: vehicle.params.read(n) for n in values}
        for name, value in values.items():
            print(f"{name}: {current[name]!r} -> {value!r}")
        if args.dry_run:
            print("dry run: nothing written")
            return 0
        confirmed: dict[str, float] = {}
        for name, value in values.items():
            try:
                confirmed[name] = vehicle.params.write(name, value)
            except GroundtuneError as err:
                done = ", ".join(f"{n}={v!r}" for n, v in confirmed.items()) or "none"
                print(f"groundtune: error: {name} not confirmed: {err}; confirmed: {done}",
                      file=sys.stderr)
                return 3
            print(f"{name} = {confirmed[name]!r} (confirmed by the vehicle)")
    return 0


class _Vehicle:
    """A connection to the vehicle of ``args.connect`` with verified parameter access."""

    def __init__(self, args: argparse.Namespace, scenario: Scenario) -> None:
        from groundtune.link.connection import Connection
        from groundtune.link.params_io import ParamIO
        from groundtune.link.profiles import load_profile

        profile = load_profile(str(scenario.vehicle.get("profile", "sitl")))
        self.conn = Connection(args.connect, signing_key=args.signing_key)
        try:
            self.conn.wait_vehicle(timeout_s=args.timeout)
        except BaseException:
            self.conn.close()
            raise
        self.params = ParamIO(self.conn, profile.param_encoding)

    def __enter__(self) -> _Vehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.params.close()
        self.conn.close()

