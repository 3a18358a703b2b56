"""Strategies side by side on the same seeds, with a paired comparison.

Each strategy variant (:func:`groundtune.evaluation.simdrive.apply_strategy`: ``paper``,
``statistical``,
``broyden``, ``reuse``, ``central``, ``noplacement``, ``+``-combinations, ``section.key=value``)
flies the same seeds of the same scenario in process
(:func:`groundtune.evaluation.montecarlo.run_campaign`).
The first strategy is the reference; for each other one, per seed:

- flight seconds ratio (other / reference) over the seeds where both succeeded, and over all;
- success discordance: seeds where only the reference succeeded, only the other, both, neither
  (with the exact two-sided McNemar p-value of the discordant pairs);
- the truth's relative error at the final gains, paired.

Also prints the Cramer-Rao flight time of the scenario (the physical limit) and the campaign
wall time. Prints one JSON object, then the tables. Never asserts anything.

Usage::

    python bench/strategies.py [--scenario paper_baseline] [--runs 100] [--workers 2]
        [--strategies paper,statistical] [--seed0 1] [--retrim] [--out-dir DIR]

A strategy may carry a display label: ``--strategies "paper,fd6:strategy.floor_sigma=6"``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from groundtune.commands.montecarlo import resolve_scenario
from groundtune.evaluation.montecarlo import (
    counterfactual_steps,
    diagnose,
    format_diagnosis,
    format_side_by_side,
    format_steps,
    information_bound,
    run_campaign,
    summarize,
)
from groundtune.evaluation.run_record import RunRecord, jsonable


def paired(ref: list[RunRecord], other: list[RunRecord]) -> dict[str, Any]:
    """Paired comparison of two campaigns on the same seeds."""
    both = [(a, b) for a, b in zip(ref, other, strict=True) if a.success and b.success]
    ratio_ok = [b.flight_s / a.flight_s for a, b in both]
    ratio_all = [b.flight_s / a.flight_s for a, b in zip(ref, other, strict=True)]
    only_ref = sum(a.success and not b.success for a, b in zip(ref, other, strict=True))
    only_other = sum(b.success and not a.success for a, b in zip(ref, other, strict=True))
    n_disc = only_ref + only_other
    p = binomtest(only_other, n_disc).pvalue if n_disc else 1.0
    err = [(_worst(a), _worst(b)) for a, b in zip(ref, other, strict=True)]
    return {
        "flight_ratio_both_success_median": _med(ratio_ok), "n_both_success": len(both),
        "flight_ratio_all_median": _med(ratio_all),
        "flight_ratio_all_p10_p90": [_pct(ratio_all, 10), _pct(ratio_all, 90)],
        "success_only_ref": only_ref, "success_only_other": only_other,
        "success_both": len(both), "success_neither": len(ref) - len(both) - n_disc,
        "mcnemar_p": float(p),
        "worst_truth_error_median": [_med([e[0] for e in err]), _med([e[1] for e in err])],
        "other_lower_truth_error": sum(b < a for a, b in err),
    }


def _worst(r: RunRecord) -> float:
    e = [abs(t - g) / abs(g) for t, g in zip(r.truth_metrics, r.targets, strict=True)]
    return max(e) if e and all(math.isfinite(x) for x in e) else math.inf


def _med(x: list[float]) -> float:
    v = [a for a in x if math.isfinite(a)]
    return float(np.median(v)) if v else math.nan


def _pct(x: list[float], q: float) -> float:
    v = [a for a in x if math.isfinite(a)]
    return float(np.percentile(v, q)) if v else math.nan


def _paired_table(name: str, p: dict[str, Any]) -> str:
    rows = [
        ("flight s ratio, both succeeded (median)",
         f"{p['flight_ratio_both_success_median']:.3g} (n={p['n_both_success']})"),
        ("flight s ratio, all seeds (median [p10, p90])",
         f"{p['flight_ratio_all_median']:.3g} [{p['flight_ratio_all_p10_p90'][0]:.3g}, "
         f"{p['flight_ratio_all_p10_p90'][1]:.3g}]"),
        ("success: only ref / only other / both / neither",
         f"{p['success_only_ref']} / {p['success_only_other']} / {p['success_both']} / "
         f"{p['success_neither']}  (McNemar p = {p['mcnemar_p']:.3g})"),
        ("worst |truth-target|/target median ref / other",
         f"{p['worst_truth_error_median'][0]:.4f} / {p['worst_truth_error_median'][1]:.4f}"),
    ]
    width = max(len(k) for k, _ in rows)
    head = f"paired: {name} vs reference"
    return "\n".join([head, "-" * len(head)] + [f"{k:<{width}}  {v}" for k, v in rows])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper_baseline")
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--strategies", default="paper,statistical")
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--retrim", action="store_true",
                    help="diagnostic: every maneuver from a fresh trim (no continuous flight)")
    ap.add_argument("--counterfactual", type=int, default=0, metavar="RUNS",
                    help="replay the Gauss-Newton steps of the first RUNS runs of each strategy "
                    "on the truth with S and gamma made exact (about 1 s per run)")
    ap.add_argument("--out-dir", type=Path, default=None,
                    help="write one JSONL file of run records per strategy here")
    args = ap.parse_args(argv)
    scenario = resolve_scenario(args.scenario)
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    parts = [s.strip() for s in args.strategies.split(",") if s.strip()]
    labels = [p.split(":", 1)[0] if ":" in p else p for p in parts]
    names = [p.split(":", 1)[1] if ":" in p else p for p in parts]
    campaigns: dict[str, list[RunRecord]] = {}
    walls: dict[str, float] = {}
    for name in names:
        t0 = time.perf_counter()
        campaigns[name] = list(run_campaign(scenario, seeds, strategy=name,
                                            workers=args.workers, progress=sys.stderr,
                                            retrim=args.retrim))
        walls[name] = time.perf_counter() - t0
        if args.out_dir is not None:
            args.out_dir.mkdir(parents=True, exist_ok=True)
            path = args.out_dir / f"{scenario.name}__{name.replace('/', '_')}.jsonl"
            path.write_text("".join(json.dumps(r.to_dict()) + "\n" for r in campaigns[name]))
    summaries = [summarize(campaigns[n]) for n in names]
    bound = information_bound(scenario)
    ref = campaigns[names[0]]
    pairs = {lab: paired(ref, campaigns[n]) for lab, n in zip(labels[1:], names[1:], strict=True)}
    out = {"scenario": scenario.name, "runs": args.runs, "workers": args.workers,
           "seeds": [seeds[0], seeds[-1]], "campaign_wall_s": walls,
           "summaries": {n: asdict(s) for n, s in zip(names, summaries, strict=True)},
           "diagnosis": {n: asdict(diagnose(campaigns[n])) for n in names},
           "retrim": args.retrim,
           "paired": pairs, "bound": asdict(bound)}
    print(json.dumps(jsonable(out)))
    print()
    print(format_side_by_side(summaries, labels))
    for label, name in zip(labels, names, strict=True):
        if label != name:
            print(f"  {label} = {name}")
    for n, p in pairs.items():
        print()
        print(_paired_table(n, p))
    for lab, n in zip(labels, names, strict=True):
        print()
        print(f"[{lab}] " + format_diagnosis(diagnose(campaigns[n]), ref[0].metric_names))
    for lab, n in zip(labels, names, strict=True):
        if args.counterfactual > 0 and "central" not in n:
            print()
            print(f"[{lab}] " + format_steps(counterfactual_steps(
                scenario, campaigns[n], max_runs=args.counterfactual)))
    print()
    print(f"Cramer-Rao: one {bound.window_s:.0f}-s maneuver at the target gains gives sigma "
          + ", ".join(f"{m} {s:.3g}" for m, s in zip(bound.metric_names, bound.sigma_one,
                                                        strict=True))
          + f"; +-2 sigma inside the threshold needs {bound.flight_s:.0f} s of flight")
    print("campaign wall s: " + ", ".join(
        f"{lab} {walls[n]:.1f} s" for lab, n in zip(labels, names, strict=True))
        + f" ({args.runs} runs each, {args.workers} workers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
