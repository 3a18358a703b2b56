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
nothing to it (-16 % with the identified LOES).

``--prediction es`` predicts the metrics the way they are measured
(:func:`groundtune.core.es_prediction.es_metrics`: the same delayed loop's q and a_z responses
on the band's log grid matched by a LOES and a delay) instead of by the loop's two slowest
poles; ``--prediction reclose`` matches the identified closed-loop response itself re-closed at
the other gains (``G / (1 - dF G)``, ``loop="reclosed"``, no back-out to an open loop).
Several ``--model`` / ``--prediction`` values are measured side by side in one run.
Measured (2026-12-22, the same campaign, seeds 1-100; 16 points), maneuver 2 -> 3, zeta median
(p90 |.|) / omega_n median (p90 |.|):

==================  ================  ================
model/prediction    zeta              omega_n
==================  ================  ================
truth/poles         -15 % (24 %)      +0 % (8 %)
truth/es            -15 % (24 %)      +1 % (9 %)
truth/reclose       +3 % (4 %)        +17 % (28 %)
estimate/poles      -16 % (26 %)      -0 % (6 %)
estimate/es         -16 % (26 %)      +0 % (7 %)
estimate/reclose    +1 % (5 %)        +14 % (23 %)
==================  ================  ================

Seeds 101-200: the same within 1 point (es and poles -16/-15 % zeta; reclose +1/+3 % zeta,
+13/+16 % omega_n). The ES match of the delayed loop is its slow poles' metrics to < 1 point
(the backed-out loop is nearly a LOES itself): the error is the back-out's, not how the
metrics are taken. Re-closing the identified response moves the error from zeta to omega_n:
the LOES's own mismatch to the loop it was fitted to (re-closing the TRUE response of the
SITL's linearized loop gives the truth's change exactly); ``bench/structural_measured.py``
re-closes the measured response instead.
Prints one JSON object, then a table. Never asserts anything. Usage::

    groundtune montecarlo scenarios/paper_fr_pair.toml --runs 100 --workers 1 --out runs.jsonl
    python bench/structural_width.py runs.jsonl [--max-index 4] [--model estimate truth]
        [--prediction poles es reclose] [--points 16]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from groundtune.core.es_prediction import DEFAULT_POINTS, es_metrics
from groundtune.core.placement import FeedbackTerm, LinearModel
from groundtune.core.structural_pool import structural_changes

# The paper SAS: delta = eta - k_alpha alpha - k_q q (the scenarios' feedback_state/sign).
TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))


def _model(theta: list[float]) -> LinearModel:
    th = np.asarray(theta, dtype=np.float64)
    return LinearModel(np.array([[th[0], th[1]], [th[3], th[4]]]), np.array([th[2], th[5]]))


def pair_errors(records: list[dict[str, Any]], max_index: int, model_of: str = "estimate",
                prediction: str = "poles", points: int = DEFAULT_POINTS
                ) -> dict[str, list[list[float]]]:
    """``"i->j"``: rows [d_zeta, d_wn, truth_zeta, truth_wn] over the sessions; ``model_of``:
    ``"estimate"`` (maneuver j's identified LOES and the session's delay, as the strategy) or
    ``"truth"`` (the truth's LOES at maneuver j's gains and its delay); ``prediction``:
    ``"poles"`` (the delayed loop's two slowest poles, as the strategy), ``"es"`` (its ES
    match on ``points`` log-spaced frequencies over the band) or ``"reclose"`` (the ES match
    of maneuver j's identified response re-closed at maneuver i's gains)."""
    out: dict[str, list[list[float]]] = {}
    theta_key, tau_key = ("theta", "tau_s") if model_of == "estimate" else ("truth_theta",
                                                                           "truth_tau_s")
    for rec in records:
        est = rec["estimates"]
        for j in range(1, min(len(est), max_index + 1)):
            if not est[j]["truth_metrics"] or not est[j][theta_key]:
                continue
            model = _model(est[j][theta_key])
            tau = float(rec[tau_key])
            loop = "reclosed" if prediction == "reclose" else "delayed"
            if prediction != "poles":
                at_j = es_metrics(model, TERMS, est[j]["gains"], est[j]["gains"], tau,
                                  points=points, loop=loop)
            for i in range(1, j):  # maneuver 1 (the open loop) is too far to count anyway
                if prediction == "poles":
                    d = structural_changes(model, TERMS, est[j]["gains"], [est[i]["gains"]],
                                           tau)[0]
                else:
                    d = at_j - es_metrics(model, TERMS, est[j]["gains"], est[i]["gains"], tau,
                                          points=points, loop=loop)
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
                        help="last maneuver of the pairs, 0-based index (4: maneuver 5)")
    parser.add_argument("--model", choices=("estimate", "truth"), nargs="+", default=["estimate"],
                        help="the LOES the change is predicted on: maneuver j's identified one "
                             "(as the strategy; default) or the truth's at its gains")
    parser.add_argument("--prediction", choices=("poles", "es", "reclose"), nargs="+",
                        default=["poles"],
                        help="the metrics of the delayed loop: its two slowest poles (as the "
                             "strategy; default) or its equivalent-system match; or the ES "
                             "match of the identified response re-closed at the other gains")
    parser.add_argument("--points", type=int, default=DEFAULT_POINTS,
                        help=f"log grid points of the es match ({DEFAULT_POINTS})")
    args = parser.parse_args()
    records = [json.loads(line) for line in args.runs.read_text().splitlines() if line.strip()]
    tables = {f"{m}/{p}": {k: summarise(v) for k, v in
                           sorted(pair_errors(records, args.max_index, m, p,
                                              args.points).items())}
              for m in args.model for p in args.prediction}
    print(json.dumps({"runs": len(records), "points": args.points, "tables": tables}))
    print(f"{'model/prediction':18} {'pair':6} {'n':>4} {'d zeta':>8} {'d wn':>8}  "
          "rel err zeta med/rms/p90    rel err wn med/rms/p90")
    rows = sorted(((key, name, s) for name, table in tables.items() for key, s in table.items()),
                  key=lambda r: (r[0], r[1]))
    for key, name, s in rows:
        z = [s[f][0] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        w = [s[f][1] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        dz, dw = s["median_change"]
        print(f"{name:18} {key:6} {s['pairs']:4d} {dz:+8.4f} {dw:+8.4f}  "
              + " / ".join(f"{x:+.2f}" if math.isfinite(x) else "nan" for x in z) + "       "
              + " / ".join(f"{x:+.2f}" if math.isfinite(x) else "nan" for x in w))


if __name__ == "__main__":
    main()
