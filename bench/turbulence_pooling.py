"""Where the joint (pooled) estimate's error at the final gains comes from (issue 15, item 1).

Flies in-process sessions of a scenario (seeds given), keeps each session's tuner history (theta_i,
cov(theta_i), gains k_i) and the truth's theta at every k_i, and at the final gains splits the
joint model's error against the truth exactly (the fit is linear in the thetas for given weights):

- ``form``: the joint fit of the truth's thetas at the flown gains, with the session's weights,
  minus the truth at the final gains (the affine-in-gains model and its locality weights);
- ``noise``: the joint fit of the estimation errors theta_i - truth_i (what the per-maneuver
  errors leave in the pooled estimate);

each with the maneuvers' own covariances as weights (``strategy.joint_weights = "own"``) and the
joint estimate's error with the pooled covariance (``"pooled"``,
:func:`groundtune.core.joint_weights.pooled_covariances`) on the same history; the mean per-maneuver
metric error of the maneuvers near the final gains (f_i < 2), the correlation of their
covariance's size (log det) with their metric error (what makes the own weights biased), and
the variance of 8-maneuver block means of the per-maneuver errors over what independent
maneuvers give (errors correlated across one flight's maneuvers).

Prints one JSON object, then a table. Never asserts.

Usage::

    python bench/turbulence_pooling.py --scenario turbulence --seeds 12,13 [--extra SPEC]
        [--save FILE.pkl | --load FILE.pkl]
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.joint import fit_joint, locality_factors  # noqa: E402
from groundtune.core.joint_weights import pooled_covariances  # noqa: E402
from groundtune.core.metrics import estimate_metrics, metric_function  # noqa: E402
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


def _rel(theta: np.ndarray, truth: np.ndarray) -> list[float]:
    g = metric_function("zeta_wn")
    return [float(x) for x in 100.0 * (g(theta) / g(truth) - 1.0)]


def _band_pct(model: Any) -> list[float]:
    m = estimate_metrics(model.theta0, model.theta_cov_at(model.gain_ref), "zeta_wn")
    return [float(x) for x in 200.0 * np.sqrt(np.diag(m.cov)) / np.asarray(m.values)]


def _block_ratio(err: np.ndarray, size: int = 8) -> list[float]:
    """Per metric: variance of ``size``-maneuver block means of the per-maneuver errors over
    what independent maneuvers give (1: no correlation between maneuvers of one flight)."""
    out = []
    for x in (err - err.mean(axis=0)).T:
        nb = x.size // size
        means = x[:nb * size].reshape(nb, size).mean(axis=1)
        out.append(float(means.var(ddof=1) / (x.var(ddof=1) / size)) if nb > 1 else math.nan)
    return out


def split(sess: dict[str, Any], upto: int | None = None) -> dict[str, Any]:
    """The decomposition of the module doc for the history up to ``upto`` maneuvers."""
    rows = sess["rows"][:upto]
    g = metric_function("zeta_wn")
    k = [r["gains"] for r in rows]
    ref = k[-1]
    f = locality_factors(k, ref, sess["max_step"], sess["locality"])
    nu0 = sess["scale_prior_dof"]
    truth = rows[-1]["truth_theta"]
    errs = [r["theta"] - r["truth_theta"] for r in rows]
    out: dict[str, Any] = {"n": len(rows), "support": float(np.sum(1.0 / f))}
    own = [r["cov"] for r in rows]
    for label, covs in (("own", own), ("pooled", pooled_covariances(own, f))):
        est = fit_joint(k, [r["theta"] for r in rows], covs, ref, nu0, f)
        form = fit_joint(k, [r["truth_theta"] for r in rows], covs, ref, nu0, f)
        noise = fit_joint(k, errs, covs, ref, nu0, f)
        out[label] = {"joint_vs_truth_pct": _rel(est.theta0, truth),
                      "band_pct": _band_pct(est), "scale": est.scale,
                      "form_pct": _rel(form.theta0, truth),
                      "noise_pct": _rel(truth + noise.theta0, truth)}
    near = [i for i, fi in enumerate(f) if fi < 2.0]
    per = np.array([g(rows[i]["theta"]) / g(rows[i]["truth_theta"]) - 1.0 for i in near])
    size = np.array([np.log(np.linalg.det(rows[i]["cov"])) for i in near])
    out["block8_var_ratio"] = _block_ratio(
        np.array([g(r["theta"]) / r["truth_metrics"] - 1.0 for r in rows[5:]]))
    out |= {"near_maneuvers": len(near),
            "near_mean_metric_err_pct": [float(x) for x in 100.0 * per.mean(axis=0)],
            "corr_cov_size_vs_err": [float(np.corrcoef(size, per[:, j])[0, 1])
                                     for j in range(2)]}
    return out


def table(results: list[dict[str, Any]]) -> str:
    """One line per session: the joint error (own / pooled weights), its parts, the bands."""
    head = (f"{'seed':>4} {'stop':<11} {'n':>3} {'own z/wn %':>13} {'form z/wn':>11} "
            f"{'noise z/wn':>12} {'band z/wn':>11} {'pooled z/wn %':>14} {'band z/wn':>11} "
            f"{'near z/wn':>11} {'corr z/wn':>10}")
    lines = [head, "-" * len(head)]

    def two(v: list[float], fmt: str = "+.2f") -> str:
        return f"{v[0]:{fmt}}/{v[1]:{fmt}}"

    for r in results:
        o, p = r["own"], r["pooled"]
        lines.append(
            f"{r['seed']:>4} {str(r['stop']):<11} {r['n']:>3} {two(o['joint_vs_truth_pct']):>13} "
            f"{two(o['form_pct']):>11} {two(o['noise_pct']):>12} {two(o['band_pct'], '.2f'):>11} "
            f"{two(p['joint_vs_truth_pct']):>14} {two(p['band_pct'], '.2f'):>11} "
            f"{two(r['near_mean_metric_err_pct']):>11} {two(r['corr_cov_size_vs_err']):>10}")
    lines.append("own/pooled: joint estimate at the final gains against the truth there, with "
                 "each maneuver's own covariance / the pooled one as weights; form: the joint "
                 "fit of the truth's thetas (own weights); noise: of the errors; band: +-2 sigma "
                 "half-width; near: mean per-maneuver error of the maneuvers with f_i < 2; "
                 "corr: of log det cov(theta_i) with the metric error, near maneuvers")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="turbulence")
    ap.add_argument("--seeds", default="12")
    ap.add_argument("--extra", default="", help="a variant spec applied to the scenario")
    ap.add_argument("--save", default="", help="pickle the sessions' histories here")
    ap.add_argument("--load", default="", help="analyse pickled sessions (comma-separated "
                    "files) instead of flying")
    args = ap.parse_args(argv)
    if args.load:
        sessions = []
        for name in args.load.split(","):
            with open(name, "rb") as fh:
                sessions += pickle.load(fh)
    else:
        sessions = []
        for seed in (int(x) for x in args.seeds.split(",")):
            sessions.append(fly(args.scenario, seed, args.extra))
            print(f"seed {seed} flown", file=sys.stderr, flush=True)
            if args.save:
                with open(args.save, "wb") as fh:
                    pickle.dump(sessions, fh)
    results = [{"seed": s["seed"], "converged": s["converged"], "stop": s["stop_reason"]}
               | split(s) for s in sessions]
    print(json.dumps({"scenario": args.scenario, "extra": args.extra, "sessions": results}))
    print(table(results))
    ratios = np.array([r["block8_var_ratio"] for r in results])
    print("block-mean variance over independent (8 maneuvers from the 6th), mean over sessions: "
          f"zeta {np.nanmean(ratios[:, 0]):.2f}, omega_n {np.nanmean(ratios[:, 1]):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
