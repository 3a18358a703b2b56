"""How well the loop structure predicts the change of the metrics between two maneuvers (issue 14).

The structural mode of the ``model_based`` strategy (``[strategy] structural_width``,
:mod:`groundtune.core.structural_pool`) moves each earlier maneuver's estimate to the latest
gains by ``d = gamma_struct(k_latest) - gamma_struct(k_i)``, the delayed loop on the latest
maneuver's identified model, and takes ``d`` to err by ``structural_width`` of itself. This
bench measures that error against the estimator-free truth on a Monte Carlo campaign's run
records (``groundtune montecarlo SCENARIO --out runs.jsonl``): for every pair of maneuvers
(i, j) of a session, ``d`` computed as the strategy does (maneuver j's model and delay) against
the truth's change ``truth(k_j) - truth(k_i)``; per metric the median, rms and 90th percentile
of ``(truth change - d) / |d|`` over the pairs, grouped by the maneuver numbers.

Measured (2026-12-22, ``paper_fr_pair`` with ``structural_width = 0.2`` and
``placement_delay = "all"``, seeds 1-100): maneuver 2 -> 3 (100 pairs) zeta -16 % median,
p90 |.| 26 %; omega_n -0 %, p90 6 % (the structure under-predicts the zeta change).

``--model truth`` computes ``d`` on the truth's own LOES at maneuver j's gains (its theta and
delay, as the run records hold them) instead of the identified one: what is left is the loop
structure's error alone, without the identification's. Measured on the same records
(2026-12-22): maneuver 2 -> 3 zeta -15 % median (p90 |.| 24 %), omega_n +0 % (p90 8 %):
the loop structure itself under-predicts the zeta change; the identification adds almost
nothing to it (-16 % with the identified LOES). Prints one JSON object, then
a table. Never asserts anything. Usage::

    groundtune montecarlo scenarios/paper_fr_pair.toml --runs 100 --workers 1 --out runs.jsonl
    python bench/structural_width.py runs.jsonl [--max-index 4] [--model estimate|truth]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from groundtune.core.placement import FeedbackTerm, LinearModel
from groundtune.core.structural_pool import structural_changes

# The paper SAS: delta = eta - k_alpha alpha - k_q q (the scenarios' feedback_state/sign).
TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))


def _model(theta: list[float]) -> LinearModel:
    th = np.asarray(theta, dtype=np.float64)
    return LinearModel(np.array([[th[0], th[1]], [th[3], th[4]]]), np.array([th[2], th[5]]))


def pair_errors(records: list[dict[str, Any]], max_index: int, model_of: str = "estimate"
                ) -> dict[str, list[list[float]]]:
    """``"i->j"``: rows [d_zeta, d_wn, truth_zeta, truth_wn] over the sessions; ``model_of``:
    ``"estimate"`` (maneuver j's identified LOES and the session's delay, as the strategy) or
    ``"truth"`` (the truth's LOES at maneuver j's gains and its delay)."""
    out: dict[str, list[list[float]]] = {}
    theta_key, tau_key = ("theta", "tau_s") if model_of == "estimate" else ("truth_theta",
                                                                           "truth_tau_s")
    for rec in records:
        est = rec["estimates"]
        for j in range(1, min(len(est), max_index + 1)):
            if not est[j]["truth_metrics"] or not est[j][theta_key]:
                continue
            model = _model(est[j][theta_key])
            for i in range(1, j):  # maneuver 1 (the open loop) is too far to count anyway
                d = structural_changes(model, TERMS, est[j]["gains"], [est[i]["gains"]],
                                       float(rec[tau_key]))[0]
                truth = np.subtract(est[j]["truth_metrics"], est[i]["truth_metrics"])
                out.setdefault(f"{i + 1}->{j + 1}", []).append([*d, *truth])
    return out


def summarise(rows: list[list[float]]) -> dict[str, Any]:
    a = np.asarray(rows, dtype=np.float64)
    d, truth = a[:, :2], a[:, 2:]
    rel = (truth - d) / np.maximum(np.abs(d), 1e-12)
    return {"pairs": int(a.shape[0]),
            "median_change": np.median(d, axis=0).tolist(),
            "rel_error_median": np.median(rel, axis=0).tolist(),
            "rel_error_rms": np.sqrt(np.mean(rel ** 2, axis=0)).tolist(),
            "rel_error_p90_abs": np.percentile(np.abs(rel), 90, axis=0).tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, help="a montecarlo --out JSONL file")
    parser.add_argument("--max-index", type=int, default=4,
                        help="last maneuver number (1-based) of the pairs (4)")
    parser.add_argument("--model", choices=("estimate", "truth"), default="estimate",
                        help="the LOES the change is predicted on: maneuver j's identified one "
                             "(as the strategy; default) or the truth's at its gains")
    args = parser.parse_args()
    records = [json.loads(line) for line in args.runs.read_text().splitlines() if line.strip()]
    table = {k: summarise(v) for k, v in
             sorted(pair_errors(records, args.max_index, args.model).items())}
    print(json.dumps({"runs": len(records), "model": args.model, "pairs": table}))
    print(f"{'pair':6} {'n':>4} {'d zeta':>8} {'d wn':>8}  rel err zeta med/rms/p90    "
          "rel err wn med/rms/p90")
    for key, s in table.items():
        z = [s[f][0] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        w = [s[f][1] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        dz, dw = s["median_change"]
        print(f"{key:6} {s['pairs']:4d} {dz:+8.4f} {dw:+8.4f}  "
              + " / ".join(f"{x:+.2f}" if math.isfinite(x) else "nan" for x in z) + "       "
              + " / ".join(f"{x:+.2f}" if math.isfinite(x) else "nan" for x in w))


if __name__ == "__main__":
    main()
