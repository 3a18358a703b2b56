"""The measured truth theta/theta_cmd (zeta, omega_n) over a grid of a scenario's two gains.

For each gain pair, :func:`groundtune.evaluation.attitude_truth.measure_attitude_truth` (the
noise-free, calm-air nonlinear loop of the scenario's autopilot personality in the scenario's
mode, a long periodic multisine on the excitation's harmonics, matched by the MIL-STD mismatch):
the figures the scenarios' notes quote to show their targets reachable and safe. Optionally
solves for the gains that reach the scenario's targets (Newton on the truth). Prints one JSON
object, then the table. Never asserts anything.

Usage::

    python bench/autopilot_gain_grid.py --scenario arduplane_pitch \
        --grid 0.08,0.12,0.16,0.2,0.25:0.3,0.4,0.5,0.6,0.8 [--solve]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from groundtune.evaluation.attitude_truth import measure_attitude_truth
from groundtune.session.scenario import Scenario, builtin_scenario


def _truth(sc: Scenario, k: tuple[float, float]) -> dict[str, float]:
    t = measure_attitude_truth(sc, dict(zip(sc.gain_names, k, strict=True)))
    return {"zeta": t.zeta, "omega_n_rad_s": t.omega_n_rad_s, "tau_s": t.tau_s,
            "gain": t.gain, "cost_per_point": t.cost_per_point}


def solve(sc: Scenario, start: tuple[float, float], iters: int = 6) -> dict[str, Any]:
    """Newton on the truth for the gains that give the scenario's targets."""
    target = np.array([m.target for m in sc.metrics])
    k = np.array(start, dtype=float)
    for _ in range(iters):
        y = np.array([_truth(sc, (k[0], k[1]))[m.name] for m in sc.metrics])
        if np.all(np.abs(y / target - 1.0) < 1e-3):
            break
        cols = []
        for i in range(2):
            dk = np.zeros(2)
            dk[i] = 0.03 * k[i]
            yi = np.array([_truth(sc, (k[0] + dk[0], k[1] + dk[1]))[m.name] for m in sc.metrics])
            cols.append((yi - y) / dk[i])
        k = k + np.linalg.solve(np.column_stack(cols), target - y)
    return {"gains": dict(zip(sc.gain_names, k.tolist(), strict=True)),
            "truth": _truth(sc, (k[0], k[1]))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="arduplane_pitch")
    ap.add_argument("--grid", required=True, help="values of gain 1 : values of gain 2")
    ap.add_argument("--solve", action="store_true")
    args = ap.parse_args(argv)
    sc = builtin_scenario(args.scenario)
    g1, g2 = ([float(x) for x in part.split(",")] for part in args.grid.split(":"))
    wall = time.monotonic()
    grid = [{"gains": [a, b], **_truth(sc, (a, b))} for a in g1 for b in g2]
    out: dict[str, Any] = {"scenario": sc.name, "gain_names": list(sc.gain_names),
                           "grid": grid}
    if args.solve:
        start = tuple(g.start or 0.5 * (g.lower + g.upper) for g in sc.gains)
        out["solution"] = solve(sc, (start[0], start[1]))
    out["wall_s"] = time.monotonic() - wall
    print(json.dumps(out))
    print(f"{sc.gain_names[0]} \\ {sc.gain_names[1]}  " + "  ".join(f"{b:>13g}" for b in g2))
    for a in g1:
        cells = [r for r in grid if r["gains"][0] == a]
        print(f"{a:<10g}" + "".join(f"  {r['zeta']:5.2f} / {r['omega_n_rad_s']:5.2f}"
                                    for r in cells))
    print("(zeta / omega_n [rad/s])")
    if args.solve:
        s = out["solution"]
        print("targets reached at " + ", ".join(f"{k} = {v:.4f}" for k, v in s["gains"].items())
              + f": zeta {s['truth']['zeta']:.4f}, omega_n {s['truth']['omega_n_rad_s']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
