"""Information per maneuver in turbulence: scatter of zeta, omega_n per sign-paired maneuver vs
the stick amplitude (and length), against the estimator-free truth (issue 15, item 1).

For each excitation variant of the scenario (``--variants``: ``+``-joined scenario overrides,
e.g. ``excitation.amplitude_deg=2``), at the truth's target gains
(:func:`groundtune.evaluation.targets.target_gains`), ``--runs`` maneuvers of the scenario are
flown on a fresh nonlinear SITL each (its turbulence and sensor noise, seed = run), identified
with the scenario's settings (frequency response, the two windows of the pair pooled). Per
variant: the per-maneuver scatter (sd) and mean error (bias) of zeta and omega_n against the
truth, the rms of the reported sigma, the +-2 sigma coverage of the truth, the scatter of the
mean of ``P`` maneuvers pooled (``--pool``: disjoint groups of P runs), and the maneuvers a
band stop needs: N = (band_sigma * sd / threshold)^2, the pooled maneuvers at which a
``band_sigma`` band of a mean of independent maneuvers is inside the threshold (no bias, no
gain changes: a lower bound for a session). The amplitude also moves the nonlinear loop away
from the truth's linearized loop: ``nl - truth`` is the truth's own nonlinear confirmation
(noise-free, periodic multisine at the variant's amplitude) minus the truth, with its
mismatch cost per point. ``--excited-grid`` identifies on the multisine's own lines
(``IdentifyOptions.excited_hz``) instead of the harmonics of the window (stick record) length,
which the scenarios use: on a 20-s pair the window grid (1/23 s) puts a heavily weighted bin
between two lines (|U| 10x below its neighbours) and the match fails or runs to the phugoid.
Prints one JSON object, then a table. Never asserts.

Usage::

    python bench/turbulence_information.py [--scenario turbulence] [--runs 12] [--pool 4]
        [--variants "excitation.amplitude_deg=1,excitation.amplitude_deg=1.5,..."]
        [--excited-grid]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.excitation import multisine_frequencies  # noqa: E402
from groundtune.core.identify import identify  # noqa: E402
from groundtune.errors import GroundtuneError  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config  # noqa: E402
from groundtune.evaluation.targets import target_gains, truth_at  # noqa: E402
from groundtune.evaluation.variants import Variant, variant  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402
from sitl_bridge.truth import truth  # noqa: E402

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
DEFAULT_VARIANTS = ("excitation.amplitude_deg=1,excitation.amplitude_deg=1.5,"
                    "excitation.amplitude_deg=2")


def _fly(setup: Variant, gains: tuple[float, ...], seed: int) -> Any:
    sc = setup.scenario
    k = dict(zip(sc.gain_names, gains, strict=True))
    cfg = sim_config(sc, k_alpha=k.get("SAS_KALPHA", 0.0), k_q=k.get("SAS_KQ", 0.0))
    exc = sc.excitation
    return fly_maneuver(Simulation(cfg, seed=seed), sc.excitation_spec(),
                        lead_s=exc["lead_s"], tail_s=exc["tail_s"])


def _nonlinear_offset(setup: Variant, gains: tuple[float, ...]) -> dict[str, float]:
    sc = setup.scenario
    k = dict(zip(sc.gain_names, gains, strict=True))
    res = truth(k.get("SAS_KALPHA", 0.0), k.get("SAS_KQ", 0.0), config=sim_config(sc),
                excitation=sc.excitation_spec(), options=setup.identify_options(), confirm=True)
    conf = res.confirmation
    if conf is None:
        return {"zeta": math.nan, "omega_n": math.nan, "cost": math.nan, "truth_cost": res.cost}
    return {"zeta": conf.zeta / res.zeta - 1.0, "omega_n": conf.omega_n / res.omega_n - 1.0,
            "cost": float(conf.cost), "truth_cost": float(res.cost)}


def measure(spec: str, setup: Variant, seeds: list[int], pool: int,
            excited_grid: bool = False) -> dict[str, Any]:
    """One excitation variant at the truth's target gains (see the module doc)."""
    sc = setup.scenario
    gains = target_gains(setup)
    truth_m = np.asarray(truth_at(setup, gains, None)[0])
    opts = setup.identify_options()
    if excited_grid:
        lines = multisine_frequencies(sc.excitation_spec())
        opts = replace(opts, excited_hz=tuple(float(f) for f in lines))
    vals, sig, fails = [], [], []
    for seed in seeds:
        try:
            idn = identify(_fly(setup, gains, seed), opts)
        except GroundtuneError as exc:
            fails.append(f"seed {seed}: {exc}")
            continue
        vals.append(idn.metrics.values)
        sig.append(np.sqrt(np.diag(idn.metrics.cov)))
    v, s = np.asarray(vals) / truth_m - 1.0, np.asarray(sig) / truth_m
    sd = v.std(axis=0, ddof=1)
    groups = v[: (len(v) // pool) * pool].reshape(-1, pool, v.shape[1]).mean(axis=1)
    pooled_sd = (groups.std(axis=0, ddof=1) if len(groups) > 1
                 else np.full(v.shape[1], math.nan))
    thresholds = np.asarray([m.threshold for m in sc.metrics])
    band = float(sc.strategy["band_sigma"])
    names = ("zeta", "omega_n")
    return {
        "variant": spec, "excited_grid": excited_grid,
        "amplitude_deg": sc.excitation["amplitude_deg"],
        "duration_s": sc.excitation["duration_s"], "maneuver_s": _maneuver_s(setup),
        "gains": list(gains), "truth": truth_m.tolist(), "maneuvers": len(v), "failed": fails,
        "rel_sd": dict(zip(names, sd.tolist(), strict=True)),
        "rel_bias": dict(zip(names, v.mean(axis=0).tolist(), strict=True)),
        "reported_rel_sigma_rms": dict(zip(names, np.sqrt((s ** 2).mean(axis=0)).tolist(),
                                           strict=True)),
        "coverage": dict(zip(names, (np.abs(v) <= 2.0 * s).mean(axis=0).tolist(), strict=True)),
        "pool": pool, "pooled_rel_sd": dict(zip(names, pooled_sd.tolist(), strict=True)),
        "maneuvers_for_band": dict(zip(names, ((band * sd / thresholds) ** 2).tolist(),
                                       strict=True)),
        "nonlinear_minus_truth": _nonlinear_offset(setup, gains),
    }


def _maneuver_s(setup: Variant) -> float:
    e = setup.scenario.excitation
    pair = e["sign_pair_gap_s"] > 0.0
    return float(e["lead_s"] + e["tail_s"] + e["duration_s"] * (2 if pair else 1)
                 + e["sign_pair_gap_s"])


def _pc(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.1f}%"


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'amp':>4} {'T s':>4} {'n':>3} {'sd z':>6} {'sd wn':>6} {'bias z':>7} "
            f"{'bias wn':>7} {'sig z':>6} {'sig wn':>6} {'cov z':>5} {'cov wn':>6} "
            f"{'pool sd z':>9} {'pool sd wn':>10} {'N z':>5} {'N wn':>5} {'nl z':>6} "
            f"{'nl wn':>6} {'nl cost':>7}")
    lines = [head, "-" * len(head)]
    for r in rows:
        sd, b, s, c = r["rel_sd"], r["rel_bias"], r["reported_rel_sigma_rms"], r["coverage"]
        p, n, nl = r["pooled_rel_sd"], r["maneuvers_for_band"], r["nonlinear_minus_truth"]
        lines.append(
            f"{r['amplitude_deg']:>4.1f} {r['duration_s']:>4.0f} {r['maneuvers']:>3} "
            f"{100 * sd['zeta']:>5.1f}% {100 * sd['omega_n']:>5.1f}% {_pc(b['zeta']):>7} "
            f"{_pc(b['omega_n']):>7} {100 * s['zeta']:>5.1f}% {100 * s['omega_n']:>5.1f}% "
            f"{100 * c['zeta']:>4.0f}% {100 * c['omega_n']:>5.0f}% "
            f"{100 * p['zeta']:>8.1f}% {100 * p['omega_n']:>9.1f}% "
            f"{n['zeta']:>5.1f} {n['omega_n']:>5.1f} {_pc(nl['zeta']):>6} {_pc(nl['omega_n']):>6} "
            f"{nl['cost']:>7.3g}")
    lines.append("sd, bias: per-maneuver estimate/truth - 1 at the target gains; sig: rms reported "
                 "sigma; cov: +-2 sigma coverage of the truth; pool sd: sd of the mean of P "
                 "maneuvers; N: maneuvers pooled for a band_sigma band inside the threshold "
                 "(no bias); nl: noise-free nonlinear loop at the amplitude vs the truth, "
                 "with its mismatch cost per point")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="turbulence")
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--pool", type=int, default=4)
    ap.add_argument("--variants", default=DEFAULT_VARIANTS)
    ap.add_argument("--excited-grid", action="store_true",
                    help="identify on the multisine's lines, not the window's harmonics")
    args = ap.parse_args(argv)
    path = SCENARIOS_DIR / f"{args.scenario}.toml"
    base = resolve_scenario(str(path) if path.exists() else args.scenario)
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    rows, t0 = [], time.perf_counter()
    for spec in args.variants.split(","):
        rows.append(measure(spec, variant(base, spec), seeds, args.pool, args.excited_grid))
        print(table(rows[-1:]).splitlines()[2] + f"  ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)
    print(json.dumps({"scenario": args.scenario, "rows": rows,
                      "wall_s": time.perf_counter() - t0}, default=float))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
