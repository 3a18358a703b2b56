"""The paper's reference figures beside ours, on the paper scenario.

Prints JSON and a table: the equivalent delay, the open-loop short period, the open-loop
sensitivity matrix dγ/dk (three ways: finite differences of the truth oracle, predicted by the
LOES identified on a noise-free maneuver 1, and the paper's), and — with ``--sessions N`` — N
tuning sessions over real MAVLink against the SITL process with their maneuvers, final gains and
γ, each scored by the truth oracle.

Run: ``.venv/bin/python bench/paper_figures.py [--sessions 5] [--speedup 20]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from groundtune.core.placement import LinearModel, predicted_sensitivity
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.truth import truth

PAPER = {"tau_s": 0.049, "open_loop": (0.80, 7.3), "maneuvers": 5, "flight_s": 65.0,
         "gains": (-0.038, 0.044), "gamma": (0.690, 4.990),
         "sensitivity": [[0.40, -0.85], [-4.00, -36.0]]}
SCENARIO = SCENARIO_DIR / "paper_baseline.toml"


def _truth(sc: Any, k: tuple[float, float], tau_s: float | None) -> Any:
    plan = sc.excitation_plan()
    return truth(k[0], k[1], config=sim_config(sc), excitation=sc.excitation_spec(),
                 options=sc.identify_options(tau_s), lead_s=plan.lead_s, tail_s=plan.tail_s)


def open_loop_figures(sc: Any) -> dict[str, Any]:
    """Delay, open-loop metrics and sensitivities at zero gains, all noise-free."""
    base = _truth(sc, (0.0, 0.0), None)
    tau = float(base.tau_s)
    steps = (0.01, 0.002)
    fd = np.zeros((2, 2))
    g0 = np.array([base.zeta, base.omega_n])
    for j, h in enumerate(steps):
        k = [0.0, 0.0]
        k[j] = h
        tr = _truth(sc, (k[0], k[1]), tau)
        fd[:, j] = (np.array([tr.zeta, tr.omega_n]) - g0) / h
    th = np.asarray(base.theta)
    a = th[[0, 1, 3, 4]].reshape(2, 2)
    b = th[[2, 5]]
    model = LinearModel(a, b)
    cfg = sc.tuner_config()
    pred = predicted_sensitivity(model, cfg.feedback, (0.0, 0.0), cfg.metric_names)
    return {"tau_s": tau, "open_loop": [float(base.zeta), float(base.omega_n)],
            "fr_match": [base.fr_match.zeta, base.fr_match.omega_n, base.fr_match.tau_s],
            "sensitivity_truth_fd": fd.tolist(), "sensitivity_loes_model": pred.tolist()}


def sessions(sc: Any, n: int, speedup: float) -> list[dict[str, Any]]:
    """n live sessions over MAVLink, each scored by the truth oracle."""
    out = []
    for seed in range(1, n + 1):
        with tempfile.TemporaryDirectory() as tmp:
            s = run_tune(TuneOptions(scenario=sc, scenario_path=SCENARIO, out_dir=Path(tmp),
                                     speedup=speedup, seed=seed, rrd=None), progress=lambda _: None)
        tr = _truth(sc, (s.gains[0], s.gains[1]), s.tau_s)
        err = [tr.zeta / 0.7 - 1.0, tr.omega_n / 5.0 - 1.0]
        out.append({"seed": seed, "converged": s.outcome.converged,
                    "maneuvers": s.outcome.maneuvers_used, "flight_s": s.outcome.flight_s,
                    "tau_s": s.tau_s, "gains": list(s.gains), "gain_2sigma":
                    [2 * x for x in s.gain_sigmas], "gamma": list(s.metrics),
                    "gamma_2sigma": [2 * x for x in s.metric_sigmas],
                    "truth": [tr.zeta, tr.omega_n], "truth_error": err,
                    "success": s.outcome.converged and max(map(abs, err)) <= 0.02})
    return out


def _table(fig: dict[str, Any], runs: list[dict[str, Any]]) -> str:
    fmt = "{:<34} {:>28} {:>28}"
    rows = [fmt.format("figure", "paper", "groundtune"),
            fmt.format("equivalent delay tau [s]", f"{PAPER['tau_s']:.3f}", f"{fig['tau_s']:.4f}"),
            fmt.format("open loop zeta, omega_n", "0.80, 7.3",
                       "{:.3f}, {:.2f}".format(*fig["open_loop"])),
            fmt.format("  classic LOES match (zeta, wn, tau)", "",
                       "{:.3f}, {:.2f}, {:.3f}".format(*fig["fr_match"]))]
    for label, key in (("dgamma/dk, truth FD", "sensitivity_truth_fd"),
                       ("dgamma/dk, maneuver-1 LOES model", "sensitivity_loes_model")):
        m = np.array(fig[key])
        ours = f"[[{m[0, 0]:+.2f}, {m[0, 1]:+.2f}], [{m[1, 0]:+.2f}, {m[1, 1]:+.1f}]]"
        rows.append(fmt.format(label, "[[+0.40, -0.85], [-4.00, -36.0]]", ours))
    for r in runs:
        rows.append(fmt.format(
            f"session seed {r['seed']}", "5 man., k=(-0.038, 0.044)",
            f"{r['maneuvers']} man., k=({r['gains'][0]:+.3f}, {r['gains'][1]:+.3f})"))
        rows.append(fmt.format(
            "   gamma (truth) / ok", "0.690, 4.990",
            "{:.3f}, {:.3f} / {}".format(*r["truth"], "ok" if r["success"] else "no")))
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=0)
    parser.add_argument("--speedup", type=float, default=20.0)
    args = parser.parse_args()
    sc = load_scenario(SCENARIO)
    fig = open_loop_figures(sc)
    runs = sessions(sc, args.sessions, args.speedup)
    print(json.dumps({"paper": PAPER, "groundtune": fig, "sessions": runs}, indent=2))
    print(_table(fig, runs))


if __name__ == "__main__":
    main()
