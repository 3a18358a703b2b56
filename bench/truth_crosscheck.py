"""Truth cross-check: the linearized-loop truth against the noise-free nonlinear loop.

For each gain point — open loop, the paper scenario's final gains (SAS_KALPHA -0.1564, SAS_KQ
+0.068, from issue 14), the gains where the former truth (the estimator limit) meets
target_06_6's targets, and the gains where the new truth meets each scenario's targets (the
target gains of paper_baseline, nonzero_start and target_06_6 by both definitions are listed) — it
prints the truth (q/eta + a_z/eta equivalent-system match) from the linearized loop and from the
noise-free nonlinear loop (periodic multisine 20 s x 7, 3 dropped, at 0.5 deg), their relative
differences and mismatch costs, the alpha/q match of the linearized loop and the estimator limit
beside them; then the nonlinear truth at the paper's final gains at 0.5, 1 and 2 deg.

    python bench/truth_crosscheck.py [--json-only]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundtune.evaluation.estimator_limit import estimator_limit  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config  # noqa: E402
from groundtune.session.scenario import Scenario, load_scenario  # noqa: E402
from sitl_bridge.truth import linear_truth, nonlinear_truth  # noqa: E402

PAPER_FINAL = (-0.1564, 0.068)
AMPLITUDES_DEG = (0.5, 1.0, 2.0)
Metric = Callable[[np.ndarray], np.ndarray]


def newton(metric: Metric, k0: tuple[float, float], goal: tuple[float, float],
           step: float = 1e-3, iterations: int = 12) -> tuple[float, float] | None:
    """Gains where ``metric`` meets ``goal`` within 0.05 % (finite-difference Newton)."""
    k = np.array(k0, dtype=np.float64)
    target = np.array(goal)
    for _ in range(iterations):
        g0 = metric(k)
        if np.all(np.abs(g0 / target - 1.0) < 5e-4):
            return float(k[0]), float(k[1])
        jac = np.column_stack([(metric(k + step * e) - g0) / step for e in np.eye(2)])
        dk = np.linalg.lstsq(jac, target - g0, rcond=None)[0]
        k = k + dk * min(1.0, 0.1 / max(float(np.max(np.abs(dk))), 1e-12))
    return None


def _targets(sc: Scenario) -> tuple[float, float]:
    t = sc.tuner_config().targets
    return float(t[0]), float(t[1])


def new_truth_metric(sc: Scenario) -> Metric:
    band = tuple(sc.identification["band_hz"])
    cfg = sim_config(sc)
    return lambda k: np.array([(m := linear_truth(cfg, band, k_alpha=k[0], k_q=k[1])).zeta,
                               m.omega_n])


def estimator_limit_metric(sc: Scenario) -> Metric:
    e = sc.excitation
    kw = dict(config=sim_config(sc), excitation=sc.excitation_spec(), lead_s=e["lead_s"],
              tail_s=e["tail_s"])
    start = sc.start_gains or (0.0, 0.0)  # the former harness held maneuver 1's delay
    tau = estimator_limit(start[0], start[1], options=sc.identify_options(None), **kw).tau_s
    opts = sc.identify_options(tau if sc.strategy["hold_tau"] else None)
    return lambda k: np.array(estimator_limit(k[0], k[1], options=opts, **kw).metrics[:2])


def gain_point(sc: Scenario, label: str, k: tuple[float, float]) -> dict[str, Any]:
    """Linear and nonlinear truth at one gain point."""
    band = tuple(sc.identification["band_hz"])
    cfg = sim_config(sc)
    lin = linear_truth(cfg, band, k_alpha=k[0], k_q=k[1])
    lin_aq = linear_truth(cfg, band, k_alpha=k[0], k_q=k[1], responses=("alpha", "q"))
    nl = nonlinear_truth(cfg, {"SAS_KALPHA": k[0], "SAS_KQ": k[1]}, band,
                         amplitude_rad=math.radians(0.5))
    lim = estimator_limit_metric(sc)(np.array(k))
    return {"point": label, "gains": list(k),
            "linear": {"zeta": lin.zeta, "omega_n": lin.omega_n, "tau_s": lin.tau_s,
                       "cost": lin.cost},
            "nonlinear_0.5deg": {"zeta": nl.match.zeta, "omega_n": nl.match.omega_n,
                                 "tau_s": nl.match.tau_s, "cost": nl.match.cost,
                                 "period_spread": max(nl.measured.period_spread)},
            "rel_diff": {"zeta": nl.match.zeta / lin.zeta - 1.0,
                         "omega_n": nl.match.omega_n / lin.omega_n - 1.0},
            "linear_alpha_q": {"zeta": lin_aq.zeta, "omega_n": lin_aq.omega_n,
                               "cost": lin_aq.cost},
            "estimator_limit": {"zeta": float(lim[0]), "omega_n": float(lim[1])}}


def amplitude_case(sc: Scenario, k: tuple[float, float]) -> list[dict[str, Any]]:
    """The nonlinear truth at the paper's final gains for growing amplitude."""
    band = tuple(sc.identification["band_hz"])
    rows = []
    for amp in AMPLITUDES_DEG:
        try:
            nl = nonlinear_truth(sim_config(sc), {"SAS_KALPHA": k[0], "SAS_KQ": k[1]}, band,
                                 amplitude_rad=math.radians(amp))
        except Exception as err:  # noqa: BLE001 (a departure at large amplitude is a result)
            rows.append({"amplitude_deg": amp, "error": f"{type(err).__name__}: {err}"})
            continue
        rows.append({"amplitude_deg": amp, "zeta": nl.match.zeta, "omega_n": nl.match.omega_n,
                     "tau_s": nl.match.tau_s, "cost": nl.match.cost,
                     "period_spread": max(nl.measured.period_spread)})
    return rows


def gap_explanation(sc: Scenario, k: tuple[float, float]) -> list[dict[str, Any]]:
    """The linearized loop's match at the paper's final gains by responses and hold model."""
    band = tuple(sc.identification["band_hz"])
    rows = []
    for responses, aliases in ((("q", "az"), 0), (("q", "az"), 20), (("alpha", "q"), 0),
                               (("alpha", "q", "az"), 0)):
        m = linear_truth(sim_config(sc), band, k_alpha=k[0], k_q=k[1], responses=responses,
                         fcs_aliases=aliases)
        rows.append({"responses": list(responses), "fcs_aliases": aliases, "zeta": m.zeta,
                     "omega_n": m.omega_n, "tau_s": m.tau_s, "cost": m.cost})
    return rows


def run() -> dict[str, Any]:
    """Every figure of the cross-check."""
    t0 = time.perf_counter()
    paper = load_scenario(ROOT / "scenarios" / "paper_baseline.toml")
    t66 = load_scenario(ROOT / "scenarios" / "target_06_6.toml")
    nonzero = load_scenario(ROOT / "scenarios" / "nonzero_start.toml")
    targets: dict[str, Any] = {}
    for name, sc, start in (("paper_baseline", paper, PAPER_FINAL),
                            ("nonzero_start", nonzero, PAPER_FINAL),
                            ("target_06_6", t66, (-0.35, 0.03))):
        targets[name] = {
            "targets": list(_targets(sc)),
            "new_truth": newton(new_truth_metric(sc), start, _targets(sc)),
            "estimator_limit": newton(estimator_limit_metric(sc), start, _targets(sc))}
    points = [("open loop", paper, (0.0, 0.0)), ("paper final (issue 14)", paper, PAPER_FINAL)]
    old66 = targets["target_06_6"]["estimator_limit"]
    if old66 is not None:
        points.append(("target_06_6 final (estimator-limit targets)", t66, old66))
    for name, sc in (("paper_baseline", paper), ("target_06_6", t66)):
        k = targets[name]["new_truth"]
        if k is not None:
            points.append((f"{name} new-truth targets", sc, k))
    rows = [gain_point(sc, label, k) for label, sc, k in points]
    return {"band_hz": list(paper.identification["band_hz"]), "grid_points": 40,
            "responses": ["q", "az"], "target_gains": targets, "points": rows,
            "amplitude": amplitude_case(paper, PAPER_FINAL),
            "linear_by_responses": gap_explanation(paper, PAPER_FINAL),
            "wall_s": time.perf_counter() - t0}


def table(res: dict[str, Any]) -> str:
    """The figures as a plain-text table."""
    out = ["gain point                                   kα       kq      | linear ζ   ωn     "
           "cost | nonlin ζ   ωn     cost  | Δζ %   Δωn % | α/q ζ  ωn    | est.lim ζ ωn"]
    for r in res["points"]:
        li, nl, d = r["linear"], r["nonlinear_0.5deg"], r["rel_diff"]
        aq, el = r["linear_alpha_q"], r["estimator_limit"]
        out.append(f"{r['point'][:44]:44s} {r['gains'][0]:+.4f} {r['gains'][1]:+.4f} | "
                   f"{li['zeta']:.4f} {li['omega_n']:.3f} {li['cost']:.3f} | "
                   f"{nl['zeta']:.4f} {nl['omega_n']:.3f} {nl['cost']:.3f} | "
                   f"{100 * d['zeta']:+.2f} {100 * d['omega_n']:+.2f} | "
                   f"{aq['zeta']:.3f} {aq['omega_n']:.3f} | {el['zeta']:.3f} {el['omega_n']:.3f}")
    out.append("")
    out.append("target gains (kα, kq)    new truth            estimator limit (former truth)")
    def fmt(k: list[float] | None) -> str:
        return "none" if k is None else f"({k[0]:+.4f}, {k[1]:+.4f})"

    for name, t in res["target_gains"].items():
        out.append(f"{name:24s} {fmt(t['new_truth']):20s} {fmt(t['estimator_limit'])}")
    out.append("")
    out.append("paper final gains, nonlinear q/a_z match vs amplitude")
    for a in res["amplitude"]:
        if "error" in a:
            out.append(f"  {a['amplitude_deg']:.1f} deg: {a['error']}")
        else:
            out.append(f"  {a['amplitude_deg']:.1f} deg: ζ {a['zeta']:.4f} ωn {a['omega_n']:.3f} "
                       f"τ {a['tau_s']:.4f} cost {a['cost']:.3f} period spread "
                       f"{a['period_spread']:.4f}")
    out.append("")
    out.append("paper final gains, linearized loop by matched responses / sampled-hold aliases")
    for g in res["linear_by_responses"]:
        out.append(f"  {'+'.join(g['responses']):12s} aliases {g['fcs_aliases']:2d}: "
                   f"ζ {g['zeta']:.4f} ωn {g['omega_n']:.3f} τ {g['tau_s']:.4f} "
                   f"cost {g['cost']:.3f}")
    return "\n".join(out)


def main() -> int:
    """Print the JSON, then the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json-only", action="store_true")
    args = p.parse_args()
    res = run()
    print(json.dumps(res, indent=2))
    if not args.json_only:
        print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
