"""Fault matrix: every fault of the relay in every phase of a real tuning session.

For each fault (drop 20 %, delay, duplicate, reorder, corrupt, link cut, vehicle restart) and
each phase (before a maneuver, during a maneuver, during a gain write, during a revert) one real
session is flown: a SITL server in this process (the quick start's scenario,
``scenarios/paper_fr_pair.toml``, non-zero pre-session gains, ``--speedup`` times real time),
a :class:`groundtune.testing.relay.FaultRelay` between it and a
:class:`groundtune.session.app.LiveDriver` over real MAVLink. The fault is switched on in both
directions when the session reaches the phase (for maneuver ``--at``) and off ``--fault-s``
wall seconds later. For the revert phase the harness aborts the session (as an operator would)
once the gains of maneuver ``--at`` are confirmed, and the fault starts with the revert.

Each cell is judged against the vehicle's true gains (read from the simulation, not from the
link) and against the files:

- ``completed``: the session ended by its stop rule, converged, and the vehicle flies the gains
  it reported; ``truth_ok`` tells whether it also succeeded by the estimator-free truth
  (:func:`groundtune.evaluation.targets.truth_at` at those gains within 2 % of both targets);
- ``safe stop, gains restored and confirmed``: the session stopped (abort, timeout, not
  converged, harness stop) and the pre-session gains are on the vehicle and were confirmed;
- ``unsafe``: anything else (gains not restored, not confirmed, a gain outside the scenario
  bounds seen on the vehicle, a failed revert);
- ``lost data``: the journal does not hold every event fed (or does not rebuild the same
  session: not resumable), or the tlog does not hold every message received and sent;
- ``wrong gains flown``: a maneuver whose estimate the session used was flown (in part) while
  the vehicle's true gains were not the ones the session believed it had set (e.g. a vehicle
  restart that reset them went unnoticed);
- ``fault not reached``: the phase never came (the harness, not the tool, failed).

The ``restart`` fault replaces the vehicle by a fresh SITL (clock from zero, parameters from
its file, i.e. the pre-session gains) at the phase, without a link loss.

With ``--stop-after N`` the harness stops a session that survived the fault after N further
estimates (the reduced matrix of the test suite); without it every session runs to its end.

Prints one JSON object, then a table. Never asserts.
Run: ``.venv/bin/python bench/faults.py [--faults drop,cut] [--phases during_write]
[--stop-after 1] [--speedup 10]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.fault_harness import (  # noqa: E402
    _GAIN_ATOL,
    FAULTS,
    PHASES,
    PRE_SESSION,
    CellSpec,
    FaultDriver,
    _Counted,
    _Fleet,
    _fly,
    _truth,
    _Watch,
)
from groundtune.evaluation.run_record import within
from groundtune.evaluation.targets import truth_at, truth_hold
from groundtune.evaluation.variants import variant
from groundtune.link.connection import Connection
from groundtune.link.tlog import read_tlog
from groundtune.protocol import session as ses
from groundtune.session.journal import (
    encode,
    read_journal,
    rebuild_session,
)
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay

__all__ = ["FAULTS", "PHASES", "CellSpec", "CellResult", "run_cell", "run_matrix",
           "format_table", "PRE_SESSION", "OK_OUTCOMES"]

SCENARIO = SCENARIO_DIR / "paper_fr_pair.toml"
COMPLETED = "completed"
SAFE_STOP = "safe stop, gains restored and confirmed"
WRONG_GAINS = "wrong gains flown"
OK_OUTCOMES = frozenset({COMPLETED, SAFE_STOP})


@dataclass(frozen=True)
class CellResult:
    """What happened in one cell (see the module doc for ``outcome``)."""

    fault: str
    phase: str
    outcome: str
    state: str
    reason: str
    restored: bool
    converged: bool
    triggered: bool
    continued: bool
    harness_stop: str
    vehicle_gains: dict[str, float]
    reported_gains: dict[str, float]
    problems: tuple[str, ...]
    journal_events: int
    tlog_messages: int
    relay: dict[str, Any]
    wall_s: float
    truth_ok: bool | None = None  # completed cells: the truth at the final gains within 2 %
    truth_metrics: tuple[float, ...] = ()





def _journal_problems(path: Path, driver: FaultDriver, watch: _Watch) -> tuple[list[str], int]:
    problems: list[str] = []
    journal = read_journal(path)
    logged = [e for e in journal.entries if not isinstance(e.event, ses.Tick)]
    if len(logged) != watch.events_fed:
        problems.append(f"journal holds {len(logged)} of {watch.events_fed} events")
    rebuilt = rebuild_session(journal.events, driver.session.config)
    same = encode(rebuilt.outcome) == encode(driver.session.outcome)
    if rebuilt.state is not driver.session.state or not same:
        problems.append(f"journal rebuilds state {rebuilt.state.value}, the session ended "
                        f"in {driver.session.state.value}")
    return problems, len(journal.entries)


def _tlog_problems(path: Path, conn: Connection, counted: _Counted) -> tuple[list[str], int]:
    reader = read_tlog(path)
    ours = theirs = 0
    last = -math.inf
    backwards = 0
    for entry in reader:
        if entry.msg.get_srcSystem() == 255:
            ours += 1
        else:
            theirs += 1
        backwards += entry.t_unix_s < last
        last = max(last, entry.t_unix_s)
    problems = []
    known = conn.received - counted.unknown_in
    if theirs != known or reader.stats.unknown_messages != counted.unknown_in:
        problems.append(f"tlog holds {theirs} of {known} received messages "
                        f"({reader.stats.unknown_messages} of {counted.unknown_in} unknown)")
    if ours != counted.sent:
        problems.append(f"tlog holds {ours} of {counted.sent} sent messages")
    if reader.stats.damaged or backwards:
        problems.append(f"tlog damaged: {reader.stats.summary()}, {backwards} backwards")
    return problems, ours + theirs


def _gain_problems(driver: FaultDriver, watch: _Watch, truth: dict[str, float]
                   ) -> tuple[str, list[str]]:
    out = driver.session.outcome
    problems = list(dict.fromkeys(watch.out_of_bounds))
    if out is None:
        return "unsafe", problems + ["the session did not end"]
    reported = dict(out.vehicle_gains)
    if out.state == "done" and out.converged:
        same = all(abs(truth[n] - reported[n]) <= _GAIN_ATOL for n in truth)
        label = COMPLETED if same else "unsafe"
        if not same:
            problems.append(f"vehicle flies {truth}, the session reported {reported}")
    else:
        same = all(abs(truth[n] - PRE_SESSION[n]) <= _GAIN_ATOL for n in truth)
        label = SAFE_STOP if (same and out.restored and out.state != "failed") else "unsafe"
        if label != SAFE_STOP:
            problems.append(f"ended {out.state} (restored={out.restored}) with {truth} on the "
                            f"vehicle; pre-session {PRE_SESSION}")
    return ("unsafe" if watch.out_of_bounds else label), problems


def run_cell(spec: CellSpec, workdir: Path) -> CellResult:
    """Fly one session through the relay with ``spec``'s fault; judge it (see the module doc)."""
    scenario = load_scenario(SCENARIO)
    run = workdir / f"{spec.fault}-{spec.phase}"
    run.mkdir(parents=True, exist_ok=True)
    relay = FaultRelay(("127.0.0.1", 9), seed=spec.seed)
    fleet = _Fleet(relay, run, scenario, spec)
    relay.start()
    t0 = time.monotonic()
    try:
        driver, watch, conn, counted = _fly(spec, scenario, f"udpout:{relay.address[0]}:"
                                            f"{relay.address[1]}", run, fleet, relay)
        truth = _truth(fleet.server)
    finally:
        relay.stop()
        fleet.close()
    return _judge(spec, driver, watch, truth, run, conn, counted, relay, time.monotonic() - t0)


def _judge(spec: CellSpec, driver: FaultDriver, watch: _Watch, truth: dict[str, float],
           run: Path, conn: Connection, counted: _Counted, relay: FaultRelay,
           wall_s: float) -> CellResult:
    label, problems = _gain_problems(driver, watch, truth)
    jp, n_journal = _journal_problems(run / "journal.jsonl", driver, watch)
    tp, n_tlog = _tlog_problems(run / "flight.tlog", conn, counted)
    if label in OK_OUTCOMES and (jp or tp):
        label = "lost data"
    if label in OK_OUTCOMES and watch.wrong_gains:
        label = WRONG_GAINS
        problems += watch.wrong_gains
    if watch.fault_on_at is None:
        label = "fault not reached"
    out = driver.session.outcome
    assert out is not None or label == "unsafe"
    metrics = _truth_metrics(truth) if label == COMPLETED else ()
    return CellResult(
        fault=spec.fault, phase=spec.phase, outcome=label,
        state=out.state if out else "running", reason=out.reason if out else "",
        restored=bool(out and out.restored), converged=bool(out and out.converged),
        triggered=watch.fault_on_at is not None, continued=watch.estimates_after > 0,
        harness_stop=watch.harness_stop, vehicle_gains=truth,
        reported_gains=dict(out.vehicle_gains) if out else {},
        problems=tuple(problems + jp + tp), journal_events=n_journal, tlog_messages=n_tlog,
        relay={k: asdict(v) for k, v in relay.stats.items()}, wall_s=round(wall_s, 1),
        truth_ok=_within_targets(metrics) if metrics else None, truth_metrics=metrics)


def _truth_metrics(gains: dict[str, float]) -> tuple[float, ...]:
    """The estimator-free truth (zeta, omega_n) at the vehicle's gains."""
    setup = variant(load_scenario(SCENARIO))
    names = setup.scenario.gain_names
    metrics, _, _ = truth_at(setup, [gains[n] for n in names], truth_hold(setup))
    return tuple(round(float(m), 4) for m in metrics)


def _within_targets(metrics: Sequence[float]) -> bool:
    sc = load_scenario(SCENARIO)
    return within(metrics, [m.target for m in sc.metrics], [m.threshold for m in sc.metrics])


# -- the matrix -------------------------------------------------------------------------------
def run_matrix(faults: Sequence[str], phases: Sequence[str], workdir: Path,
               **spec_kw: Any) -> list[CellResult]:
    """Every (fault, phase) cell in order."""
    out = []
    for phase in phases:
        for fault in faults:
            res = run_cell(CellSpec(fault, phase, **spec_kw), workdir)
            print(f"  {phase:16s} {fault:10s} {res.outcome} ({res.wall_s:.0f} s)",
                  file=sys.stderr, flush=True)
            out.append(res)
    return out


def format_table(results: Sequence[CellResult]) -> str:
    """Phases as rows, faults as columns; the outcome in each cell."""
    faults = list(dict.fromkeys(r.fault for r in results))
    phases = list(dict.fromkeys(r.phase for r in results))
    cell = {(r.phase, r.fault): r for r in results}
    short = {COMPLETED: "completed", SAFE_STOP: "safe stop (restored)"}

    def text(r: CellResult) -> str:
        if r.outcome == COMPLETED:
            return f"completed, truth {'ok' if r.truth_ok else 'off'}"
        return short.get(r.outcome, r.outcome)

    width = max(22, *(len(text(r)) for r in results))
    lines = ["phase            | " + " | ".join(f"{f:{width}s}" for f in faults)]
    lines.append("-" * len(lines[0]))
    for p in phases:
        row = [text(cell[p, f]) if (p, f) in cell else "-" for f in faults]
        lines.append(f"{p:16s} | " + " | ".join(f"{c:{width}s}" for c in row))
    bad = [r for r in results if r.outcome not in OK_OUTCOMES]
    done = [r for r in results if r.outcome == COMPLETED]
    lines.append(f"{len(results) - len(bad)}/{len(results)} cells completed or safe stop"
                 f" (safe stop = {SAFE_STOP}); {len(done)} completed, "
                 f"{sum(bool(r.truth_ok) for r in done)} of them succeeded by the truth")
    lines += [f"  {r.phase}/{r.fault}: {r.outcome}: {'; '.join(r.problems)}" for r in bad]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--faults", default=",".join(FAULTS), help="comma list of " + ",".join(FAULTS))
    p.add_argument("--phases", default=",".join(PHASES), help="comma list of " + ",".join(PHASES))
    p.add_argument("--at", type=int, default=1, help="maneuver index whose phase is faulted")
    p.add_argument("--fault-s", type=float, default=None,
                   help="fault length [s wall] (default: 1.5 s, a cut 5 s)")
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--stop-after", type=int, default=None,
                   help="harness stop after N estimates past the fault (default: run to the end)")
    p.add_argument("--out", type=Path, default=None, help="keep run files here")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="faults-") as tmp:
        work = args.out if args.out is not None else Path(tmp)
        results = run_matrix(args.faults.split(","), args.phases.split(","), work,
                             at_maneuver=args.at, fault_s=args.fault_s, speedup=args.speedup,
                             seed=args.seed, stop_after=args.stop_after)
    print(json.dumps({"cells": [asdict(r) for r in results]}, indent=1))
    print(format_table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
