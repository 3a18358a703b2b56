"""``groundtune report JOURNAL``: the static report of a tuning session (PNG figures + HTML).

Reads the session journal, and the ``flight.tlog`` next to it when there is one (for the maneuver
time histories, Fig. 4), and writes the paper's Figures 4-8 and ``report.html`` (figures embedded,
with the final table) to ``--out`` (default: ``report/`` beside the journal). Nothing opens a
window. See :mod:`groundtune.viz.report` for what each figure shows.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from groundtune.errors import DataError, GroundtuneError
from groundtune.session.journal import Journal, read_journal

__all__ = ["register", "run_report", "load_journal", "load_series", "make_report"]

_SIGNALS = ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad")


def load_journal(path: Path) -> Journal:
    """Read a journal; every way it can be unusable becomes one :class:`DataError`.

    Raises
    ------
    DataError
        If the file is missing, not a file, not UTF-8 text, or not a groundtune journal.
    """
    if not path.exists():
        raise DataError(f"journal {str(path)!r} does not exist")
    if not path.is_file():
        raise DataError(f"journal {str(path)!r} is not a file")
    try:
        return read_journal(path)
    except GroundtuneError:
        raise
    except UnicodeDecodeError as err:
        raise DataError(f"journal {str(path)!r} is not UTF-8 text: {err}") from err
    except (KeyError, TypeError, ValueError, AttributeError, json.JSONDecodeError) as err:
        raise DataError(f"journal {str(path)!r} has a malformed record: "
                        f"{type(err).__name__}: {err}") from err


def load_series(tlog: Path, profile: str) -> dict[str, tuple[Any, Any]]:
    """The Fig. 4 signals (vehicle time [s], SI values) read from a tlog with a profile.

    Raises
    ------
    DataError
        If the profile lacks one of the signals or the tlog holds none of them.
    """
    from groundtune.link.profiles import load_profile
    from groundtune.link.telemetry import Telemetry
    from groundtune.link.tlog import TlogReader

    tel = Telemetry(load_profile(profile))
    for entry in TlogReader(tlog):
        tel.feed(entry.msg)
    missing = [n for n in _SIGNALS if n not in tel.profile.sources]
    if missing:
        raise DataError(f"profile {profile!r} has no source for {missing}")
    series = {n: tel.series(n) for n in _SIGNALS}
    empty = [n for n, s in series.items() if len(s) == 0]
    if empty:
        raise DataError(f"{tlog}: no samples of {empty}")
    return {n: (np.asarray(s.t_s, dtype=np.float64), np.asarray(s.values, dtype=np.float64))
            for n, s in series.items()}


def _profile_of(journal: Journal) -> str:
    raw = journal.header.get("scenario", {}).get("raw", {})
    vehicle = raw.get("vehicle", {}) if isinstance(raw, dict) else {}
    return str(vehicle.get("profile", "sitl")) if isinstance(vehicle, dict) else "sitl"


def make_report(journal_path: Path, out_dir: Path | None = None,
                tlog: Path | None = None) -> Any:
    """Read the journal (and the tlog beside it) and write the report; returns ReportFiles.

    ``tlog`` defaults to ``flight.tlog`` in the journal's directory; when that is absent or
    unusable, Fig. 4 is skipped and the reason is written in the page's notes.

    Raises
    ------
    DataError
        If the journal is unusable (see :func:`load_journal`), has no accepted estimate, or an
        explicitly given ``tlog`` does not exist.
    """
    from groundtune.viz.report import write_report
    from groundtune.viz.report_data import report_data

    journal = load_journal(journal_path)
    data = report_data(journal, str(journal_path))
    out = out_dir if out_dir is not None else journal_path.parent / "report"
    if tlog is not None and not tlog.is_file():
        raise DataError(f"tlog {str(tlog)!r} does not exist (leave out --tlog to use "
                        f"flight.tlog beside the journal, or skip Fig. 4)")
    tlog = tlog if tlog is not None else journal_path.parent / "flight.tlog"
    notes: list[str] = []
    series = None
    if not tlog.is_file():
        notes.append(f"Fig. 4 skipped: no tlog at {tlog}")
    else:
        try:
            series = load_series(tlog, _profile_of(journal))
        except GroundtuneError as err:
            notes.append(f"Fig. 4 skipped: {err}")
    if journal.truncated:
        notes.append("the journal's last line was incomplete and was skipped")
    return write_report(data, out, series, notes=notes)


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "report", help="static report of a session: PNG figures (paper Figs. 4-8) and HTML",
        description="Write the paper's Figures 4-8 for a tuning session (time histories from "
        "flight.tlog beside the journal, s-plane pole migration, theta, gamma and gains with "
        "±2 sigma) as PNG files and one self-contained report.html with the final table.")
    p.add_argument("journal", metavar="JOURNAL", type=Path, help="the session's journal.jsonl")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: report/ beside the journal)")
    p.add_argument("--tlog", type=Path, default=None, metavar="FILE",
                   help="tlog for Fig. 4 (default: flight.tlog beside the journal)")
    p.set_defaults(func=run_report)
    return p


def run_report(args: argparse.Namespace) -> int:
    """Run ``groundtune report``; prints the files written and the notes."""
    files = make_report(args.journal, args.out, args.tlog)
    for key in sorted(files.figures):
        print(f"{key}: {files.figures[key]}")
    print(f"html: {files.html}")
    for note in files.notes:
        print(f"note: {note}")
    return 0
