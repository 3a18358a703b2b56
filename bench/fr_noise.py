"""Per-maneuver statistics of the frequency-response identifier at fixed gains (issues 14, 15).

Flies maneuvers of ``paper_fr_pair`` (sign pairs: u, 3 s, -u; 1 deg multisine) in the
in-process SITL at FIXED gains, each from trim on a fresh nonlinear SITL with its own seed, and
identifies each with the scenario's frequency-response settings. Per condition it prints the
per-maneuver bias against the estimator-free truth (:func:`groundtune.evaluation.targets.
truth_at`, with its standard error), the scatter, the mean reported sigma / scatter, and the
+-2 sigma coverage of the truth, for zeta and omega_n. Conditions:

- ``calm-pair``: calm air, the scenario's sensor noise, the pair pooled (the product);
- ``calm-single``: the same flights, only the first (+u) window identified;
- ``turb3-pair``: Dryden W20 = 3 m/s and 2x sensor noise (scenarios/turbulence.toml's air);
- ``turb3-single``: that, first window only;
- ``turb7.7-pair``: W20 = 7.7 m/s (MIL-F-8785C light, low altitude) and 2x noise.

Each row is identified with the covariance models of ``--covariances`` (``sensor``: the sensor
noise carried through the closed loop; ``residual``: the fit residuals' white power; see
groundtune/core/es_covariance.py). Prints one JSON object, then a table. Never asserts anything.

Usage::

    python bench/fr_noise.py [--runs 100] [--calm-runs 300] [--seed0 1]
        [--gains -0.124 0.060] [--conditions calm-pair,calm-single,turb3-pair,turb7.7-pair]
        [--covariances sensor,residual]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.maneuver_stats import (  # noqa: E402
    METRIC_NAMES,
    bias_cell,
    coverage,
    identify_each,
    per_metric,
    ruled_table,
    scenario_with,
)
from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.identify import Identification, IdentifyOptions, identify  # noqa: E402
from groundtune.core.identify_fr import identify_frequency_response  # noqa: E402
from groundtune.core.record import ShortPeriodRecord  # noqa: E402
from groundtune.core.sign_pair import split_sign_pair  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config, sim_gains  # noqa: E402
from groundtune.evaluation.targets import truth_at  # noqa: E402
from groundtune.evaluation.variants import Variant  # noqa: E402
from groundtune.session.scenario import Scenario  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402

PAPER_GAINS = (-0.124, 0.060)  # the paper scenario's converged gains (SAS_KALPHA, SAS_KQ)


@dataclass(frozen=True)
class Condition:
    label: str
    sitl: dict[str, float]
    paired: bool


CONDITIONS = {
    "calm-pair": Condition("calm-pair", {}, True),
    "calm-single": Condition("calm-single", {}, False),
    "turb3-pair": Condition("turb3-pair", {"noise_scale": 2.0, "turbulence_w20_m_s": 3.0}, True),
    "turb3-single": Condition("turb3-single", {"noise_scale": 2.0, "turbulence_w20_m_s": 3.0},
                              False),
    "turb7.7-pair": Condition("turb7.7-pair", {"noise_scale": 2.0, "turbulence_w20_m_s": 7.7},
                              True),
}


def _scenario(covariance: str) -> Scenario:
    return scenario_with(resolve_scenario("paper_fr_pair"), "identification",
                         {"covariance": covariance}, f"covariance={covariance}")


def _fly(sc: Scenario, gains: tuple[float, ...], seed: int, sitl: dict[str, float]
         ) -> ShortPeriodRecord:
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    exc = sc.excitation
    sim = Simulation(sim_config(sc, k_alpha=k_alpha, k_q=k_q, **sitl), seed=seed)
    return fly_maneuver(sim, sc.excitation_spec(), lead_s=exc["lead_s"], tail_s=exc["tail_s"])


def measure(cond: Condition, gains: tuple[float, ...], seeds: list[int],
            covariances: tuple[str, ...]) -> list[dict[str, Any]]:
    """One row per covariance model: the same flights, identified once per model."""
    scenarios = {c: _scenario(c) for c in covariances}
    first = scenarios[covariances[0]]
    truth = np.asarray(truth_at(Variant(first), gains, None)[0])
    records = [_fly(first, gains, seed, cond.sitl) for seed in seeds]
    rows = []
    for cov, sc in scenarios.items():
        identify_one = partial(_identify, opts=sc.identify_options(), paired=cond.paired)
        samples = identify_each(records, identify_one)
        rows.append(_row(cond, cov, gains, truth, samples.values, samples.sigmas,
                         samples.failed))
    return rows


def _identify(rec: ShortPeriodRecord, opts: IdentifyOptions, paired: bool) -> Identification:
    """The pooled pair, or (not ``paired``) its first (+u) window alone."""
    if paired:
        return identify(rec, opts)
    assert opts.sign_pair_s is not None
    return identify_frequency_response(split_sign_pair(rec, opts.sign_pair_s)[0], opts)


def _row(cond: Condition, cov: str, gains: tuple[float, ...], truth: np.ndarray,
         v: np.ndarray, s: np.ndarray, fails: int) -> dict[str, Any]:
    n = v.shape[0]
    sd = v.std(axis=0, ddof=1)
    bias = v.mean(axis=0) / truth - 1.0
    return {
        "condition": cond.label, "covariance": cov, "sitl": cond.sitl, "paired": cond.paired,
        "gains": list(gains), "maneuvers": n, "failed": fails, "truth": per_metric(truth),
        "rel_bias": per_metric(bias), "rel_bias_se": per_metric(sd / truth / np.sqrt(n)),
        "rel_scatter": per_metric(sd / truth),
        "sigma_over_scatter": per_metric(np.sqrt(np.mean(s**2, axis=0)) / sd),
        "coverage_of_truth": per_metric(coverage(v, s, truth)),
    }


def _table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'condition':<14} {'cov':<9} {'n':>4} {'bias z %':>13} {'bias wn %':>13} "
            f"{'sd z %':>7} {'sd wn %':>7} {'sig/sd z':>8} {'sig/sd wn':>9} {'cov z':>6} "
            f"{'cov wn':>6}")
    lines: list[str] = []
    z, w = METRIC_NAMES
    for r in rows:
        b, se = r["rel_bias"], r["rel_bias_se"]
        lines.append(
            f"{r['condition']:<14} {r['covariance']:<9} {r['maneuvers']:>4} "
            f"{bias_cell(b[z], se[z])} {bias_cell(b[w], se[w])} "
            f"{100 * r['rel_scatter'][z]:>7.2f} {100 * r['rel_scatter'][w]:>7.2f} "
            f"{r['sigma_over_scatter'][z]:>8.2f} {r['sigma_over_scatter'][w]:>9.2f} "
            f"{100 * r['coverage_of_truth'][z]:>5.0f}% {100 * r['coverage_of_truth'][w]:>5.0f}%")
    return ruled_table(head, lines, "bias: mean per-maneuver estimate vs the truth ± its standard "
                       "error; sd: scatter; sig/sd: rms reported sigma / scatter (1 is honest); "
                       "cov: +-2 sigma bands covering the truth (0.90-0.98 wanted)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--calm-runs", type=int, default=300, help="maneuvers of the calm-pair row")
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--gains", type=float, nargs=2, default=PAPER_GAINS)
    ap.add_argument("--conditions", default="calm-pair,calm-single,turb3-pair,turb7.7-pair")
    ap.add_argument("--covariances", default="sensor,residual")
    args = ap.parse_args(argv)
    gains = tuple(float(g) for g in args.gains)
    covs = tuple(c.strip() for c in args.covariances.split(","))
    rows, t0 = [], time.perf_counter()
    for label in args.conditions.split(","):
        cond = CONDITIONS[label.strip()]
        runs = args.calm_runs if cond.label == "calm-pair" else args.runs
        rows += measure(cond, gains, list(range(args.seed0, args.seed0 + runs)), covs)
        print(f"{cond.label}: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
              flush=True)
    print(json.dumps({"rows": rows, "wall_s": time.perf_counter() - t0}))
    print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
