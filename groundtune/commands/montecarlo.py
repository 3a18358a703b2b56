"""``groundtune montecarlo SCENARIO``: a campaign of in-process tuning sessions over seeds.

Each run is one complete session (the session machine and tuner driving the SITL in process,
:mod:`groundtune.evaluation.simdrive`) with its own seed ``seed0 + i``; the runs go to
``--workers`` local
processes or to a dask.distributed scheduler (``--dask ADDRESS``). Progress goes to stderr;
one JSON line per run goes to ``--out`` (and to stdout with ``--json``); a few summary lines
end the output (:func:`~groundtune.evaluation.montecarlo.format_brief`), or with ``--full`` the
whole table with the Cramer-Rao bound and the diagnosis.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

from groundtune.errors import ScenarioError
from groundtune.evaluation.montecarlo import (
    diagnose,
    format_brief,
    format_diagnosis,
    format_summary,
    information_bound,
    run_campaign,
    summarize,
)
from groundtune.evaluation.run_record import RunRecord, jsonable
from groundtune.evaluation.variants import STRATEGY_VARIANTS
from groundtune.session.scenario import Scenario, load_scenario

__all__ = ["register", "run_montecarlo", "resolve_scenario"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``montecarlo`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "montecarlo",
        help="run N in-process tuning sessions over seeds and score them against the truth",
        description="Monte Carlo of complete tuning sessions against the in-process SITL: "
        "success (declared converged and truth within the threshold), false convergence, "
        "maneuvers and flight time, coverage of the +-2 sigma bands, and the Cramer-Rao bound.",
    )
    parser.add_argument("scenario", metavar="SCENARIO",
                        help="a scenario file (.toml) or a built-in name (paper_baseline, ...)")
    parser.add_argument("--runs", type=int, default=100, metavar="N", help="sessions (100)")
    parser.add_argument("--workers", type=int, default=2, metavar="W",
                        help="local worker processes (2)")
    parser.add_argument("--strategy", default="paper", metavar="S",
                        help="changes to the scenario, joined by '+': section.key=value "
                        "(e.g. strategy.band_sigma=2.5) or a named variant: "
                        + ", ".join(v for v in STRATEGY_VARIANTS if v != "paper")
                        + "; 'paper' (the default) runs the scenario as it is")
    parser.add_argument("--seed0", type=int, default=1, metavar="SEED",
                        help="first seed; the runs use seed0, seed0 + 1, ... (1)")
    parser.add_argument("--dask", default=None, metavar="ADDRESS",
                        help="run on this dask.distributed scheduler instead of local processes")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE.jsonl",
                        help="write one JSON line per run here")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON line per run and a JSON summary on stdout")
    parser.add_argument("--retrim", action="store_true",
                        help="diagnostic: fly every maneuver from a fresh trim instead of one "
                        "continuous flight (isolates the flight condition's drift)")
    parser.add_argument("--full", action="store_true",
                        help="the full table (every coverage row, the Cramer-Rao bound) and the "
                        "diagnosis, instead of the few summary lines")
    parser.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    parser.set_defaults(func=run_montecarlo)
    return parser


def resolve_scenario(name: str) -> Scenario:
    """A scenario from a path or a built-in name."""
    return load_scenario(name)


def run_montecarlo(args: argparse.Namespace, out: IO[str] | None = None) -> int:
    """Run the campaign of the parsed arguments; return the exit status."""
    stdout = sys.stdout if out is None else out
    if args.runs < 1:
        raise ScenarioError(f"--runs must be >= 1, got {args.runs}")
    scenario = resolve_scenario(args.scenario)
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    sink = None if args.out is None else args.out.open("w", encoding="utf-8")
    try:
        records = run_campaign(
            scenario, seeds, strategy=args.strategy, workers=args.workers,
            dask_address=args.dask, progress=None if args.no_progress else sys.stderr,
            retrim=args.retrim,
            on_record=None if sink is None else lambda r: _write_line(sink, r))
    finally:
        if sink is not None:
            sink.close()
    summary = summarize(records)
    bound = information_bound(scenario)
    if args.json:
        for rec in records:
            _write_line(stdout, rec)
        stdout.write(json.dumps({"summary": _plain(summary), "bound": _plain(bound),
                                 "diagnosis": _plain(diagnose(records))}) + "\n")
    elif args.full:
        stdout.write(format_summary(summary, bound) + "\n\n")
        stdout.write(format_diagnosis(diagnose(records), records[0].metric_names) + "\n")
    else:
        stdout.write(format_brief(summary, bound) + "\n(--full: every coverage row, the "
                     "bound and the diagnosis)\n")
    return 0


def _write_line(stream: IO[str], rec: RunRecord) -> None:
    stream.write(json.dumps(rec.to_dict()) + "\n")
    stream.flush()


def _plain(obj: Any) -> Any:
    return jsonable(asdict(obj))
