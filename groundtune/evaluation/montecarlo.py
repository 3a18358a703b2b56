"""Monte Carlo campaigns of in-process tuning sessions, their summary, and the information bound.

- :func:`run_campaign`: N sessions of :func:`groundtune.evaluation.simdrive.run_session`, one seed
  each, on W local processes (``concurrent.futures``) or on a dask.distributed cluster
  (``dask_address``), with a progress line on stderr. Same seeds -> same records, whichever
  executor ran them (each session is deterministic in its seed).
- :func:`summarize` and the tables :func:`format_summary`, :func:`format_brief`,
  :func:`format_side_by_side` (:mod:`groundtune.evaluation.campaign_summary`: the campaign
  metrics as a pure function of the run records, and their coverage conventions),
  :func:`information_bound` (:mod:`groundtune.evaluation.information_bound`) and
  :func:`diagnose`, :func:`counterfactual_steps` (:mod:`groundtune.evaluation.diagnosis`) are
  re-exported here: the summary, the Cramer-Rao bound the strategies are compared with, and
  where the sessions go wrong.
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import IO, Any

from groundtune.errors import ScenarioError
from groundtune.evaluation.campaign_summary import (
    HELD_SIGMA_RATIO,
    CampaignSummary,
    Coverage,
    Rate,
    Spread,
    format_brief,
    format_side_by_side,
    format_summary,
    is_held,
    summarize,
    wilson_interval,
)
from groundtune.evaluation.diagnosis import (
    Diagnosis,
    StepScore,
    counterfactual_steps,
    diagnose,
    format_diagnosis,
    format_steps,
    gn_quads,
    replayed_gains,
)
from groundtune.evaluation.information_bound import InformationBound, information_bound
from groundtune.evaluation.run_record import RunRecord
from groundtune.evaluation.simdrive import run_session
from groundtune.evaluation.targets import target_gains
from groundtune.evaluation.variants import variant
from groundtune.session.scenario import Scenario

__all__ = ["Rate", "Spread", "Coverage", "CampaignSummary", "InformationBound", "is_held",
           "HELD_SIGMA_RATIO", "format_brief",
           "run_campaign", "summarize", "information_bound", "wilson_interval",
           "format_summary", "format_side_by_side", "Diagnosis", "diagnose", "format_diagnosis",
           "StepScore", "counterfactual_steps", "format_steps", "replayed_gains", "gn_quads"]

ProgressFn = Callable[[int, int, RunRecord], None]


# --- campaigns ----------------------------------------------------------------------------------


def _task(seed: int, scenario: Scenario, strategy: str, truth_target: tuple[float, ...],
          truth_every: bool, retrim: bool) -> RunRecord:
    """One session (top level so that process pools and dask can pickle it)."""
    return run_session(scenario, seed, strategy=strategy, truth_every=truth_every,
                       truth_target=truth_target, retrim=retrim)


def run_campaign(scenario: Scenario, seeds: Sequence[int], *, strategy: str = "paper",
                 workers: int = 1, dask_address: str | None = None,
                 progress: IO[str] | None = None, truth_every: bool = True, retrim: bool = False,
                 on_record: Callable[[RunRecord], None] | None = None) -> tuple[RunRecord, ...]:
    """Run one in-process session per seed; return the records in seed order.

    Parameters
    ----------
    scenario, strategy : the base scenario and a variant spec (``evaluation.variants``).
    seeds : one session per seed (the target gains are the variant's).
    workers : local processes (1: in this process); ignored with ``dask_address``.
    dask_address : scheduler address of a dask.distributed cluster (``tcp://127.0.0.1:8786``).
    progress : stream for the progress line (None: silent).
    truth_every : oracle at every maneuver's gains too (per-maneuver coverage).
    retrim : diagnostic: every maneuver from a fresh trim (see ``simdrive.run_session``).
    on_record : called with each record as it completes (completion order).
    """
    if workers < 1:
        raise ScenarioError(f"workers must be >= 1, got {workers}")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError("seeds must be distinct")
    target = target_gains(variant(scenario, strategy))  # also validates the spec
    args = (scenario, strategy, target, truth_every, retrim)
    bar = _Progress(progress, len(seeds), f"{scenario.name} [{strategy}]")
    done: dict[int, RunRecord] = {}
    for rec in _executor(seeds, args, workers, dask_address):
        done[rec.seed] = rec
        bar.update(rec)
        if on_record is not None:
            on_record(rec)
    bar.close()
    return tuple(done[s] for s in seeds)


def _executor(seeds: Sequence[int], args: tuple[Any, ...], workers: int,
              dask_address: str | None) -> Iterable[RunRecord]:
    if dask_address is not None:
        yield from _on_dask(seeds, args, dask_address)
    elif workers == 1 or len(seeds) <= 1:
        for s in seeds:
            yield _task(s, *args)
    else:
        ctx = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(_task, s, *args) for s in seeds]
            for fut in as_completed(futures):
                yield fut.result()


def _on_dask(seeds: Sequence[int], args: tuple[Any, ...], address: str) -> Iterable[RunRecord]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ScenarioError("--dask needs dask.distributed: pip install 'groundtune[dask]'"
                            ) from err
    with Client(address, timeout=30) as client:  # type: ignore[no-untyped-call]
        futures = client.map(_task, list(seeds), *[[a] * len(seeds) for a in args], pure=False)
        for fut in dask_completed(futures):  # type: ignore[no-untyped-call]
            yield fut.result()


class _Progress:
    """A one-line progress bar on a text stream."""

    def __init__(self, stream: IO[str] | None, total: int, label: str) -> None:
        self.stream, self.total, self.label = stream, total, label
        self.n = self.converged = self.success = 0
        self.t0 = time.perf_counter()

    def update(self, rec: RunRecord) -> None:
        self.n += 1
        self.converged += rec.converged
        self.success += rec.success
        if self.stream is None:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.n * (self.total - self.n)
        filled = int(30 * self.n / max(self.total, 1))
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] "
                          f"{self.n}/{self.total} converged {self.converged} "
                          f"success {self.success}  {el:.0f} s, ETA {eta:.0f} s ")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.write("\n")
            self.stream.flush()
