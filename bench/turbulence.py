"""Turbulence campaigns (issue 15, item 1) scored against the estimator-free truth.

For each turbulence scenario (``turbulence``: Dryden W20 = 3 m/s, ``turbulence_light``:
MIL-F-8785C light, W20 = 7.7 m/s; both the quick start's configuration of
``scenarios/paper_fr_pair.toml`` with 2x sensor noise) and each configuration, seeds
``seed0 .. seed0+runs-1`` (the same seeds everywhere), in process (:func:`run_campaign`):

- ``mb/fr-pair``: the scenario as is, the product's best configuration: the model-based
  strategy, the frequency-response identifier on q and a_z, sign-paired maneuvers (u, 3 s, -u);
- ``mb/fr-single``: the same with single (unpaired) maneuvers;
- ``mb/ee``: the model-based strategy with the equation-error identifier, unpaired, the
  coloured-residual covariance (the scenarios' configuration before session 4);
- ``paper/ee``: the paper's finite-difference strategy, equation error, unpaired, coloured
  residual covariance, floor_sigma 2 (likewise).

Per cell: success (declared converged AND the truth within 2 % of both targets), false
convergence, budget exhaustion (stop reason ``budget``; for each, the final +-band_sigma band of
the joint estimate against the threshold and whether the truth there was within it; the same
line for every run in ``final_estimates``), safety-gate
refusals of a gain update (the session stops; the reasons are counted by kind), departures
(``VehicleDeparted`` from the SITL; the messages are listed), other endings, median flight
seconds of the converged runs, and for zeta and omega_n the per-maneuver bias (mean over
accepted maneuvers of estimate/truth - 1 at the gains flown) with the +-2 sigma coverage of the
truth. Prints one JSON object, then a table. ``--extra SPEC`` adds ``+SPEC`` to every
configuration (e.g. ``excitation.duration_s=20``) to measure a scenario setting both ways.
Never asserts.

Usage::

    python bench/turbulence.py [--runs 10] [--seed0 1] [--workers 1]
        [--scenarios turbulence,turbulence_light]
        [--configs mb/fr-pair,mb/fr-single,mb/ee,paper/ee] [--extra SPEC] [--seeds 9,13]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.evaluation.montecarlo import run_campaign, summarize  # noqa: E402
from groundtune.evaluation.run_record import RunRecord  # noqa: E402
from groundtune.evaluation.variants import variant  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"

_UNPAIRED_EE = ("identification.method=equation_error+excitation.sign_pair_gap_s=0"
                "+identification.covariance=residual+identification.coloured=true")

#: label -> variant spec applied to the scenario (groundtune.evaluation.variants); "" = as is.
CONFIGS: dict[str, str] = {
    "mb/fr-pair": "",
    "mb/fr-single": "excitation.sign_pair_gap_s=0",
    "mb/ee": _UNPAIRED_EE,
    "paper/ee": "strategy.name=paper+strategy.floor_sigma=2+" + _UNPAIRED_EE,
}

ENDINGS = ("success", "false_convergence", "budget", "refused", "departure", "other")


def _ending(rec: RunRecord) -> str:
    if "departed" in rec.reason:
        return "departure"
    if rec.success:
        return "success"
    if rec.converged:
        return "false_convergence"
    if rec.stop_reason == "budget":
        return "budget"
    if rec.refusals:
        return "refused"
    return "other"


def _refusal_kind(reason: str) -> str:
    for kind in ("unstable with the", "gain margin", "phase margin", "not stable enough",
                 "predicted zeta", "exceeds the maximum", "outside ["):
        if kind in reason:
            return kind.strip("[ ")
    return reason[:60]


def _at_budget(rec: RunRecord, band_sigma: float) -> str:
    """The stop band at the budget: half-width / threshold per metric, the truth's error."""
    parts = []
    for name, v, s, t, thr, tr in zip(rec.metric_names, rec.final_metrics, rec.final_sigma,
                                      rec.targets, rec.thresholds, rec.truth_metrics,
                                      strict=False):
        parts.append(f"{name} est {100 * (v / t - 1):+.1f}% band {band_sigma:g}s "
                     f"+-{100 * band_sigma * s / t:.1f}% (thr {100 * thr:.0f}%) truth "
                     f"{100 * (tr / t - 1):+.1f}%")
    return f"seed {rec.seed}: " + "; ".join(parts)


def cell(label: str, scenario: str, records: list[RunRecord],
         band_sigma: float = 2.0) -> dict[str, Any]:
    """One scenario x configuration: rates, endings with their causes, bias and coverage."""
    n = len(records)
    endings = Counter(_ending(r) for r in records)
    summary = summarize(records)
    cov = {c.name: c for c in summary.coverage}
    per_maneuver = {}
    for name in ("zeta", "omega_n_rad_s"):
        c = cov.get(f"per-maneuver gamma.{name}")
        per_maneuver[name] = (None if c is None else
                              {"rel_bias": c.rel_bias, "coverage": c.rate.value, "n": c.rate.n,
                               "sigma_ratio": c.sigma_ratio})
    refusals = Counter(_refusal_kind(x) for r in records for x in r.refusals)
    return {
        "scenario": scenario, "config": label, "spec": CONFIGS[label], "runs": n,
        "seeds": [r.seed for r in records],
        **{k: endings[k] / n for k in ("success", "false_convergence", "budget")},
        "refused": endings["refused"], "departures": endings["departure"],
        "other": endings["other"],
        "refusal_kinds": dict(refusals),
        "refusal_causes": [f"seed {r.seed} after maneuver {r.maneuvers}: {r.refusals[-1]}"
                           for r in records if _ending(r) == "refused"],
        "budget_causes": [_at_budget(r, band_sigma) for r in records
                          if _ending(r) == "budget"],
        "false_convergence_causes": [_at_budget(r, band_sigma) for r in records
                                     if _ending(r) == "false_convergence"],
        "final_estimates": [_at_budget(r, band_sigma) for r in records],
        "departure_causes": [f"seed {r.seed} maneuver {r.maneuvers}: {r.reason}"
                             for r in records if _ending(r) == "departure"],
        "other_causes": [f"seed {r.seed}: {r.state} {r.reason}"
                         for r in records if _ending(r) == "other"],
        "median_flight_s": summary.flight_s.median,
        "median_maneuvers": float(sorted(r.maneuvers for r in records)[n // 2]),
        "per_maneuver": per_maneuver,
    }


def _pct(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f}%"


def table(cells: list[dict[str, Any]]) -> str:
    head = (f"{'scenario':<17} {'config':<12} {'runs':>4} {'succ':>6} {'false':>6} "
            f"{'budget':>6} {'ref':>3} {'dep':>3} {'oth':>3} {'med s':>6} {'bias z':>7} "
            f"{'cov z':>6} {'bias wn':>7} {'cov wn':>6}")
    lines = [head, "-" * len(head)]
    for c in cells:
        z, w = c["per_maneuver"]["zeta"] or {}, c["per_maneuver"]["omega_n_rad_s"] or {}
        med = c["median_flight_s"]
        lines.append(
            f"{c['scenario']:<17} {c['config']:<12} {c['runs']:>4} {_pct(c['success']):>6} "
            f"{_pct(c['false_convergence']):>6} {_pct(c['budget']):>6} {c['refused']:>3} "
            f"{c['departures']:>3} {c['other']:>3} "
            f"{'n/a' if not math.isfinite(med) else f'{med:.0f}':>6} "
            f"{_pct(z.get('rel_bias')):>7} {_pct(z.get('coverage')):>6} "
            f"{_pct(w.get('rel_bias')):>7} {_pct(w.get('coverage')):>6}")
    lines.append("succ = converged and truth within 2 % of both targets; false = converged, truth "
                 "outside; budget = stopped at max_maneuvers; ref = stopped by a safety-gate "
                 "refusal; dep = departures (VehicleDeparted); oth = other endings; "
                 "med s = median flight s of converged runs; bias = mean per-maneuver "
                 "estimate/truth - 1 at the flown gains; cov = +-2 sigma coverage of the truth")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scenarios", default="turbulence,turbulence_light")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--extra", default="", help="+-joined spec added to every configuration")
    ap.add_argument("--seeds", default="", help="comma-separated seeds (instead of --seed0/--runs)")
    args = ap.parse_args(argv)
    seeds = ([int(x) for x in args.seeds.split(",")] if args.seeds
             else list(range(args.seed0, args.seed0 + args.runs)))
    cells = []
    for name in args.scenarios.split(","):
        path = SCENARIOS_DIR / f"{name}.toml"
        scenario = resolve_scenario(str(path) if path.exists() else name)
        for label in args.configs.split(","):
            spec = "+".join(p for p in (CONFIGS[label], args.extra) if p) or "paper"
            records = run_campaign(scenario, seeds, strategy=spec, workers=args.workers,
                                   progress=sys.stderr)
            band = float(variant(scenario, spec).scenario.strategy["band_sigma"])
            cells.append(cell(label, name, records, band) | {"spec": spec})
            print(table(cells[-1:]).splitlines()[2], file=sys.stderr, flush=True)
    print(json.dumps({"cells": cells, "extra": args.extra}, default=float))
    print(table(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
