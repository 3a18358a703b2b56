"""Per-maneuver scatter of ζ and ωn ÷ the Cramér–Rao bound, per identifier, on the same seeds.

For each configuration (a scenario, optionally with ``identification.KEY=VALUE`` overrides): at
the truth's target gains (:func:`groundtune.evaluation.simdrive.target_gains`), ``--runs``
maneuvers of the scenario, each from trim on a fresh nonlinear SITL with its own noise seed,
identified with the scenario's settings (equation error: the delay held at the noise-free
stick-to-elevator estimate at the start gains, as a session holds maneuver 1's; frequency
response: the delay
fitted). Reports the standard deviation of ζ and ωn over the maneuvers ÷ the bound of
:func:`groundtune.evaluation.information_bound.information_bound` for the same measurement
model (aim ≤ 1.5), the mean error against the truth (bias, which the bound does not count),
and the ±2σ coverage of the truth by each maneuver's reported band. Prints one JSON object,
then a table. Never asserts anything.

Usage::

    python bench/information_bound_scatter.py [--runs 60] [--seed0 1]
        [--at target|start]
        [--configs "ee=paper_baseline,fr=paper_no_alpha,fr+alpha=paper_no_alpha:channels=..."]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.maneuver_stats import (  # noqa: E402
    coverage,
    identify_each,
    per_metric,
    ruled_table,
    scenario_with,
)
from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.identify import identify  # noqa: E402
from groundtune.evaluation.information_bound import information_bound  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config  # noqa: E402
from groundtune.evaluation.targets import target_gains, truth_at  # noqa: E402
from groundtune.evaluation.variants import Variant  # noqa: E402
from groundtune.session.scenario import Scenario  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402

DEFAULT_CONFIGS = ("ee=paper_baseline,fr=paper_no_alpha,"
                   "fr+alpha=paper_no_alpha:channels=q,az,alpha")


def _configs(text: str) -> list[tuple[str, str, dict[str, str]]]:
    out: list[tuple[str, str, dict[str, str]]] = []
    for piece in text.split(","):
        if "=" in piece.split(":")[0] or not out:
            label, _, rest = piece.partition("=")
            name, _, over = rest.partition(":")
            out.append((label, name, {}))
            if over:
                key, _, value = over.partition("=")
                out[-1][2][key] = value
        else:  # a comma inside an override's value
            label, name, over = out[-1]
            key = list(over)[-1]
            over[key] += "," + piece
    return out


def _scenario(name: str, overrides: dict[str, str]) -> Scenario:
    base = resolve_scenario(name)
    if not overrides:
        return base
    return scenario_with(base, "identification", overrides, f"{overrides}")


def _fly(sc: Scenario, gains: tuple[float, ...], seed: int, noise: bool = True) -> Any:
    k = dict(zip(sc.gain_names, gains, strict=True))
    over: dict[str, Any] = {"k_alpha": k.get("SAS_KALPHA", 0.0), "k_q": k.get("SAS_KQ", 0.0)}
    if not noise:
        over["noise_scale"] = 0.0
    exc = sc.excitation
    return fly_maneuver(Simulation(sim_config(sc, **over), seed=seed), sc.excitation_spec(),
                        lead_s=exc["lead_s"], tail_s=exc["tail_s"])


def measure(label: str, sc: Scenario, seeds: list[int], at: str = "target") -> dict[str, Any]:
    gains = target_gains(Variant(sc)) if at == "target" else tuple(
        sc.start_gains or tuple(0.0 for _ in sc.gain_names))
    truth_metrics, _, _ = truth_at(Variant(sc), gains, None)
    bound = information_bound(sc, gains)
    opts = sc.identify_options()
    if opts.method == "equation_error":  # the held delay: maneuver 1's, noise-free
        start = sc.start_gains or tuple(0.0 for _ in sc.gain_names)
        opts = sc.identify_options(identify(_fly(sc, start, 0, noise=False), opts).delay.tau_s)
    samples = identify_each(seeds, lambda seed: identify(_fly(sc, gains, seed), opts))
    v, s = samples.values, samples.sigmas
    sd = v.std(axis=0, ddof=1)
    truth_v = np.asarray(truth_metrics)
    names = bound.metric_names

    def per(x: Any) -> dict[str, float]:
        return per_metric(x, names)

    return {
        "label": label, "scenario": sc.name, "method": bound.method,
        "outputs": list(bound.outputs), "delay_free": bound.delay_free,
        "gains": list(gains), "truth": per(truth_v),
        "maneuvers": int(v.shape[0]), "failed": samples.failed,
        "bound_sigma": per(bound.sigma_one),
        "scatter_sd": per(sd),
        "scatter_over_bound": per(sd / np.asarray(bound.sigma_one)),
        "reported_sigma_rms": per(np.sqrt(np.mean(s ** 2, axis=0))),
        "rel_bias_vs_truth": per(v.mean(axis=0) / truth_v - 1.0),
        "coverage_of_truth": per(coverage(v, s, truth_v)),
        "coverage_of_mean": per(coverage(v, s, v.mean(axis=0))),
    }


def _table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'config':<10} {'method':<18} {'outputs':<12} {'n':>4} {'sd/CRB z':>9} "
            f"{'sd/CRB wn':>9} {'CRB z %':>8} {'CRB wn %':>8} {'bias z':>7} {'bias wn':>7} "
            f"{'cov z':>6} {'cov wn':>6}")
    lines: list[str] = []
    for r in rows:
        z, w = "zeta", "omega_n_rad_s"
        lines.append(
            f"{r['label']:<10} {r['method']:<18} {','.join(r['outputs']):<12} "
            f"{r['maneuvers']:>4} {r['scatter_over_bound'][z]:>9.2f} "
            f"{r['scatter_over_bound'][w]:>9.2f} "
            f"{100 * r['bound_sigma'][z] / r['truth'][z]:>7.2f}% "
            f"{100 * r['bound_sigma'][w] / r['truth'][w]:>7.2f}% "
            f"{100 * r['rel_bias_vs_truth'][z]:>6.1f}% {100 * r['rel_bias_vs_truth'][w]:>6.1f}% "
            f"{100 * r['coverage_of_truth'][z]:>5.0f}% {100 * r['coverage_of_truth'][w]:>5.0f}%")
    return ruled_table(head, lines, "sd/CRB: per-maneuver scatter / Cramer-Rao bound (aim <= "
                       "1.5); CRB %: the bound relative to the truth; bias: mean estimate vs the "
                       "truth; cov: +-2 sigma bands covering the truth")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", default=DEFAULT_CONFIGS)
    ap.add_argument("--runs", type=int, default=60)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--at", default="target", choices=("target", "start"),
                    help="gains: the truth's target gains (default) or the scenario's start gains")
    args = ap.parse_args(argv)
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    rows, t0 = [], time.perf_counter()
    for label, name, over in _configs(args.configs):
        rows.append(measure(label, _scenario(name, over), seeds, args.at))
        print(f"{label}: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(json.dumps({"rows": rows, "wall_s": time.perf_counter() - t0},
                     default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))
    print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
