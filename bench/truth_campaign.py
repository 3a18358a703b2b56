"""Strategy × identifier campaigns on the same seeds, scored against the estimator-free truth.

Each configuration is a scenario (file or built-in name) with an optional strategy/identification
override (:func:`groundtune.evaluation.simdrive.apply_strategy` spec). Every session is scored
against :func:`sitl_bridge.truth.truth` (the equivalent-system match of the closed loop's q/η and
a_z/η responses): **success = declared converged AND the truth within the threshold (2 %) of both
targets at the final gains**; false convergence = declared converged, truth outside.

Per configuration: success, false convergence, converged, median and p90 flight seconds of the
converged runs, the truth's relative error at the final gains, the ±2σ coverage of γ per
maneuver (every accepted maneuver's estimate against the truth at the gains it flew) and of the
final γ. Prints one JSON object, then the side-by-side table. With ``--out-dir`` every run
record is appended to ``DIR/<label>.jsonl`` as it completes (a long campaign can be re-scored
with ``--rescore DIR``). Never asserts anything.

Usage::

    python bench/truth_campaign.py [--runs 100] [--seed0 1] [--workers 1] [--out-dir DIR]
        [--configs "mb/fr=paper_model_based:identification.method=frequency_response,..."]
    python bench/truth_campaign.py --rescore DIR

A configuration is ``LABEL=SCENARIO`` or ``LABEL=SCENARIO:SPEC`` (e.g.
``mb/fr+alpha=paper_model_based:identification.channels=q,az,alpha``).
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

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.evaluation.montecarlo import (  # noqa: E402
    CampaignSummary,
    format_side_by_side,
    run_campaign,
    summarize,
)
from groundtune.evaluation.run_record import RunRecord, jsonable, record_from_dict  # noqa: E402

DEFAULT_CONFIGS = ("mb/fr=paper_model_based:identification.method=frequency_response,"
                   "paper/ee=paper_baseline,"
                   "paper/fr=paper_baseline:identification.method=frequency_response,"
                   "mb/ee=paper_model_based")


def parse_configs(text: str) -> list[tuple[str, str, str]]:
    """``LABEL=SCENARIO[:SPEC],...`` -> [(label, scenario, spec)] (spec "paper": as is)."""
    out = []
    for part in filter(None, (p.strip() for p in _split(text))):
        label, _, rest = part.partition("=")
        scenario, _, spec = rest.partition(":")
        if not label or not scenario:
            raise SystemExit(f"bad configuration {part!r}: LABEL=SCENARIO[:SPEC]")
        out.append((label, scenario, spec or "paper"))
    return out


def _split(text: str) -> list[str]:
    """Split on commas that start a new ``LABEL=`` (a spec's value may hold commas)."""
    parts: list[str] = []
    for piece in text.split(","):
        if "=" in piece.split(":")[0] or not parts:
            parts.append(piece)
        else:
            parts[-1] += "," + piece
    return parts


def _row(label: str, s: CampaignSummary) -> dict[str, Any]:
    cov = {c.name: c for c in s.coverage}

    def rate(name: str) -> dict[str, Any] | None:
        c = cov.get(name)
        return None if c is None else {"rate": c.rate.value, "n": c.rate.n,
                                       "sigma_ratio": c.sigma_ratio, "rel_bias": c.rel_bias}

    return {
        "label": label, "scenario": s.scenario, "strategy": s.strategy, "runs": s.runs,
        "success": s.success.value, "success_ci": [s.success.lo, s.success.hi],
        "false_convergence": s.false_convergence.value, "converged": s.converged.value,
        "median_flight_s": s.flight_s.median, "p90_flight_s": s.flight_s.p90,
        "final_error": {n: sp.median for n, sp in s.final_error},
        "per_maneuver_coverage": {n: rate(f"per-maneuver gamma.{n}")
                                  for n in ("zeta", "omega_n_rad_s")},
        "final_coverage": {n: rate(f"gamma.{n}") for n in ("zeta", "omega_n_rad_s")},
    }


def _table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'config':<14} {'runs':>4} {'success':>8} {'false':>6} {'conv':>6} "
            f"{'med s':>6} {'|dz|':>6} {'|dwn|':>6} {'cov z':>12} {'cov wn':>12}")
    lines = [head, "-" * len(head)]
    for r in rows:
        pm = r["per_maneuver_coverage"]

        def c(name: str, pm: dict[str, Any] = pm) -> str:
            v = pm.get(name)
            return "n/a" if v is None else f"{100 * v['rate']:.1f}%/{v['n']}"

        fe = r["final_error"]
        lines.append(
            f"{r['label']:<14} {r['runs']:>4} {100 * r['success']:>7.1f}% "
            f"{100 * r['false_convergence']:>5.1f}% {100 * r['converged']:>5.1f}% "
            f"{r['median_flight_s']:>6.0f} {100 * fe.get('zeta', math.nan):>5.1f}% "
            f"{100 * fe.get('omega_n_rad_s', math.nan):>5.1f}% {c('zeta'):>12} "
            f"{c('omega_n_rad_s'):>12}")
    lines.append("success = declared converged and the truth (sitl_bridge.truth) within 2 % of "
                 "both targets; false = converged, truth outside; |dz|, |dwn| = median truth "
                 "error at the final gains; cov = per-maneuver +-2 sigma coverage of the truth "
                 "/ maneuvers")
    return "\n".join(lines)


def _load(path: Path) -> list[RunRecord]:
    recs = [record_from_dict(json.loads(line)) for line in path.read_text().splitlines()
            if line.strip()]
    return sorted(recs, key=lambda r: r.seed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", default=DEFAULT_CONFIGS)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out-dir", type=Path, default=None)
    ap.add_argument("--rescore", type=Path, default=None, metavar="DIR",
                    help="summarize the run records in DIR/*.jsonl instead of flying")
    args = ap.parse_args(argv)
    summaries: list[tuple[str, CampaignSummary]] = []
    wall: dict[str, float] = {}
    if args.rescore is not None:
        for path in sorted(args.rescore.glob("*.jsonl")):
            summaries.append((path.stem.replace("__", "/"), summarize(_load(path))))
    else:
        seeds = list(range(args.seed0, args.seed0 + args.runs))
        for label, name, spec in parse_configs(args.configs):
            scenario = resolve_scenario(name)
            sink = None
            if args.out_dir is not None:
                args.out_dir.mkdir(parents=True, exist_ok=True)
                sink = (args.out_dir / (label.replace("/", "__") + ".jsonl")).open("w")
            t0 = time.perf_counter()

            def keep(rec: RunRecord, sink: Any = sink) -> None:
                if sink is not None:
                    sink.write(json.dumps(jsonable(asdict(rec))) + "\n")
                    sink.flush()

            records = run_campaign(scenario, seeds, strategy=spec, workers=args.workers,
                                   progress=sys.stderr, on_record=keep)
            wall[label] = time.perf_counter() - t0
            if sink is not None:
                sink.close()
            summaries.append((label, summarize(records)))
    rows = [_row(label, s) for label, s in summaries]
    print(json.dumps({"rows": rows, "wall_s": wall}, default=float))
    print(_table(rows))
    print()
    print(format_side_by_side([s for _, s in summaries], [label for label, _ in summaries]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
