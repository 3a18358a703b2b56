"""Where the joint (pooled) estimate's error at the final gains comes from (issue 15, item 1).

Flies in-process sessions of a scenario (seeds given), keeps each session's tuner history (theta_i,
cov(theta_i), gains k_i) and the truth's theta at every k_i, and at the final gains splits the
joint model's error against the truth exactly (the fit is linear in the thetas for given weights):

- ``form``: the joint fit of the truth's thetas at the flown gains, with the session's weights,
  minus the truth at the final gains (the affine-in-gains model and its locality weights);
- ``noise``: the joint fit of the estimation errors theta_i - truth_i (what the per-maneuver
  errors leave in the pooled estimate), split further into
  ``mean`` (the errors' plain locality-weighted mean) and ``weighting`` (the GLS weights' share);
- ``jensen``: mean over the pooled maneuvers of gamma(theta_i) against gamma(pooled theta)
  (the metrics are nonlinear in theta).

Prints one JSON object per seed (stdout, JSON lines), then a table. Never asserts.

Usage::

    python bench/turbulence_pooling.py --scenario turbulence --seeds 12,13 [--extra SPEC]
        [--save FILE.pkl]
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.joint import fit_joint, locality_factors  # noqa: E402
from groundtune.core.metrics import metric_function  # noqa: E402
from groundtune.evaluation import simdrive  # noqa: E402
from groundtune.evaluation.targets import truth_at, truth_hold  # noqa: E402
from groundtune.evaluation.variants import variant  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"


def fly(scenario_name: str, seed: int, spec: str) -> dict[str, Any]:
    """One session; its history (gains, theta, cov, metrics) and the truth at every gain set."""
    from sitl_bridge.sim import Simulation

    path = SCENARIOS_DIR / f"{scenario_name}.toml"
    scenario = resolve_scenario(str(path) if path.exists() else scenario_name)
    setup = variant(scenario, spec or "paper")
    sc = setup.scenario
    flight = simdrive._Flight(setup, Simulation(simdrive.sim_config(sc), seed=seed),
                              simdrive.ses.Session(sc.session_config(mode="sim")), seed=seed)
    simdrive._drive(flight)
    out = flight.machine.outcome
    hist = flight.machine.tuner_state.history
    hold = truth_hold(setup)
    rows = []
    for rec in hist:
        obs = rec.observation
        t_m, t_th, _ = truth_at(setup, rec.plan.gains, None if rec.plan.index == 0 else hold)
        rows.append({"gains": np.asarray(rec.plan.gains), "theta": np.asarray(obs.theta),
                     "cov": np.asarray(obs.theta_cov), "truth_theta": np.asarray(t_th),
                     "truth_metrics": np.asarray(t_m), "role": rec.plan.role})
    cfg = sc.tuner_config()
    st = sc.strategy
    return {"seed": seed, "converged": out.converged, "reason": out.reason,
            "stop_reason": None if out.stop is None else out.stop.reason,
            "final_gains": None if out.stop is None else np.asarray(out.stop.gains),
            "rows": rows, "max_step": np.asarray(cfg.max_step),
            "locality": float(st["locality"]), "scale_prior_dof": float(st["scale_prior_dof"]),
            "targets": np.asarray(cfg.targets)}


def split(sess: dict[str, Any], upto: int | None = None) -> dict[str, Any]:
    """The decomposition of the module doc for the history up to ``upto`` maneuvers."""
    rows = sess["rows"][:upto]
    g = metric_function("zeta_wn")
    k = [r["gains"] for r in rows]
    ref = k[-1]
    f = locality_factors(k, ref, sess["max_step"], sess["locality"])
    covs = [r["cov"] for r in rows]
    est = fit_joint(k, [r["theta"] for r in rows], covs, ref, sess["scale_prior_dof"], f)
    form = fit_joint(k, [r["truth_theta"] for r in rows], covs, ref, sess["scale_prior_dof"], f)
    errs = [r["theta"] - r["truth_theta"] for r in rows]
    noise = fit_joint(k, errs, covs, ref, sess["scale_prior_dof"], f)
    w = 1.0 / f
    plain = np.sum([wi * e for wi, e in zip(w, errs, strict=True)], axis=0) / np.sum(w)
    truth_th = rows[-1]["truth_theta"]
    gt = g(truth_th)

    def rel(theta: np.ndarray) -> list[float]:
        return [float(x) for x in 100.0 * (g(theta) / gt - 1.0)]

    near = [i for i, fi in enumerate(f) if fi < 2.0]
    per = np.array([g(rows[i]["theta"]) / g(rows[i]["truth_theta"]) - 1.0 for i in near])
    wt = w[near] / np.sum(w[near])
    sd = np.sqrt(np.diag(est.theta_cov_at(ref)))
    return {
        "n": len(rows), "support": float(np.sum(w)), "scale": est.scale,
        "joint_vs_truth_pct": rel(est.theta0),
        "form_pct": rel(form.theta0),
        "noise_pct": rel(truth_th + noise.theta0),
        "plain_mean_pct": rel(truth_th + plain),
        "near_maneuvers": len(near),
        "near_metric_err_weighted_pct": [float(x) for x in 100 * (wt @ per)],
        "near_metric_err_mean_pct": [float(x) for x in 100 * per.mean(axis=0)],
        "theta_err_over_sd": [float(x) for x in noise.theta0 / sd],
        "theta_joint": [float(x) for x in est.theta0],
        "theta_truth": [float(x) for x in truth_th],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="turbulence")
    ap.add_argument("--seeds", default="12")
    ap.add_argument("--extra", default="")
    ap.add_argument("--save", default="")
    args = ap.parse_args(argv)
    sessions = []
    for s in (int(x) for x in args.seeds.split(",")):
        sess = fly(args.scenario, s, args.extra)
        sessions.append(sess)
        res = split(sess)
        print(json.dumps({"seed": s, "converged": sess["converged"],
                          "stop": sess["stop_reason"]} | res), flush=True)
        if args.save:
            with open(args.save, "wb") as fh:
                pickle.dump(sessions, fh)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
