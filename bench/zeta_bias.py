"""Decomposition of the per-maneuver zeta bias of the frequency-response identifier (issue 14).

At FIXED gains (default: the truth's target gains of ``paper_fr_pair``, where its sessions
converge) one sign-paired maneuver of the scenario (u, 3 s, -u) is flown in the in-process
nonlinear SITL and identified with the scenario's settings; zeta and omega_n are compared with
the estimator-free truth (:func:`groundtune.evaluation.targets.truth_at`, the linearized loop).

Cells (all relative to the truth):

- ``free 0.1deg``: noise-free (``noise_scale = 0``) at 0.1 deg, where the airframe is linear:
  the method's own error (transients, quadrature, band edges, weighting);
- ``free 1deg``: noise-free at the scenario's 1 deg; minus the 0.1 deg cell it is the
  airframe's amplitude-dependent (odd-order) response;
- ``free 0.5deg``: between the two (the airframe's response is not monotone in amplitude);
- ``free 1deg after open`` / ``after same``: the same, flown as a session does: after the
  open-loop maneuver and a gain write / after a maneuver at the same gains, ``settle_s`` of
  settling, no retrim: the previous 1-deg maneuver leaves the airspeed ~1.5 % above trim
  (its even-order response, which the sign pair doubles instead of cancelling), so this one
  flies at another point of the airframe's piecewise-linear aerodynamic tables;
- ``free Xdeg V xR`` (``trim`` cells): from a trim at R times the scenario's airspeed against
  the truth linearized at that trim: the 1-deg estimate moves with the trim, the 0.1 and
  0.5 deg ones do not (the airframe's amplitude-dependent response, not the identifier);
- ``noisy 1deg`` / ``noisy 1deg after open``: the scenario's sensor noise over ``--runs``
  seeds; the mean minus the matching noise-free cell is the noise-induced bias. Coverage:
  the +-2 sigma band covering the truth.

Measured (2026-12-22, target gains -0.1254/0.0600, seeds 1-100): method -0.19 % (0.1 deg),
airframe at 1 deg from trim -0.04 %, noise -0.07±0.08 % (coverage 92 %); flown after another
1-deg maneuver +0.69 % noise-free (+1.03 % noisy, coverage 81 %, the sessions' 82 %); from a
trim at 1.015 / 0.985 x the airspeed +1.05 / -0.94 % at 1 deg, 0.00 % at 0.1 and 0.5 deg. The
campaign confirms it: ``montecarlo --retrim`` (every maneuver from a fresh trim) 100/0 %,
per-maneuver zeta coverage 95 %, bias +0.02 %, against 97/3 %, 82 %, +0.82 % flown
continuously.

``--options`` adds the same cells for identifier variants (``IdentifyOptions`` overrides as
``key=value[;key=value]``, e.g. ``quadrature=spline;phugoid=true``). Prints one JSON object,
then a table. Never asserts anything. Usage::

    python bench/zeta_bias.py [--runs 100] [--gains KA KQ]
        [--cells free,after,trim,noisy,noisy_after]
        [--options "quadrature=spline"]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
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
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from groundtune.core.record import ShortPeriodRecord  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config, sim_gains  # noqa: E402
from groundtune.evaluation.targets import target_gains, truth_at  # noqa: E402
from groundtune.evaluation.variants import Variant  # noqa: E402
from groundtune.session.scenario import Scenario  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402

TRIM_RATIOS = (0.985, 1.0, 1.015)  # trim airspeed / the scenario's ("trim" cells)


def _fly(sc: Scenario, gains: tuple[float, ...], seed: int, amplitude_deg: float,
         noise_scale: float, before: str, airspeed_m_s: float | None = None
         ) -> ShortPeriodRecord:
    """One maneuver at ``gains``. ``before``: "" from trim; "open": after the open-loop maneuver
    and a gain write, "same": after one at the same gains (``settle_s`` between), as sessions
    fly; ``airspeed_m_s``: trimmed there instead of the scenario's airspeed."""
    exc = sc.excitation
    spec = replace(sc.excitation_spec(), amplitude_rad=float(np.radians(amplitude_deg)))
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    start = (0.0, 0.0) if before == "open" else (k_alpha, k_q)
    trim = {} if airspeed_m_s is None else {"airspeed_m_s": airspeed_m_s}
    sim = Simulation(sim_config(sc, k_alpha=start[0], k_q=start[1], noise_scale=noise_scale,
                                **trim), seed=seed)
    if before:
        fly_maneuver(sim, spec, lead_s=exc["lead_s"], tail_s=exc["tail_s"])
        sim.set_gains(k_alpha, k_q)
        sim.advance(float(sc.session["settle_s"]))
    return fly_maneuver(sim, spec, lead_s=exc["lead_s"], tail_s=exc["tail_s"])


def _parse_options(text: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in text.split(";"))):
        key, value = item.split("=", 1)
        low = value.strip().lower()
        out[key.strip()] = True if low == "true" else False if low == "false" else value.strip()
    return out


def _cell(label: str, sc: Scenario, opts: IdentifyOptions, gains: tuple[float, ...],
          truth: np.ndarray, seeds: list[int], amplitude_deg: float, noise_scale: float,
          before: str, airspeed_m_s: float | None = None) -> dict[str, Any]:
    flights = (_fly(sc, gains, seed, amplitude_deg, noise_scale, before, airspeed_m_s)
               for seed in seeds)
    samples = identify_each(flights, lambda rec: identify(rec, opts))
    v, s = samples.values, samples.sigmas
    n = v.shape[0]
    rel = v / truth - 1.0
    se = rel.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(2)
    return {"cell": label, "maneuvers": n, "failed": samples.failed,
            "amplitude_deg": amplitude_deg, "noise_scale": noise_scale,
            "flown_after": before or "trim", "trim_airspeed_m_s": airspeed_m_s,
            "rel_bias": per_metric(rel.mean(axis=0)), "rel_bias_se": per_metric(se),
            "rel_scatter": per_metric(rel.std(axis=0, ddof=1) if n > 1 else np.zeros(2)),
            "sigma_rel": per_metric(np.sqrt(np.mean(s**2, axis=0)) / truth),
            "coverage_of_truth": per_metric(coverage(v, s, truth))}


def measure(sc: Scenario, gains: tuple[float, ...], extra: dict[str, Any], cells: set[str],
            seeds: list[int]) -> list[dict[str, Any]]:
    """The rows of one identifier variant (``extra``: IdentifyOptions overrides)."""
    opts = replace(sc.identify_options(), **extra)
    truth = np.asarray(truth_at(Variant(sc), gains, None)[0])
    tag = ";".join(f"{k}={v}" for k, v in extra.items()) or "scenario"
    noise = float(sc.sitl.get("noise_scale", 1.0))
    plan: list[tuple[str, list[int], float, float, str]] = []
    if "free" in cells:
        plan += [("free 0.1deg", seeds[:1], 0.1, 0.0, ""), ("free 0.5deg", seeds[:1], 0.5, 0.0, ""),
                 ("free 1deg", seeds[:1], 1.0, 0.0, "")]
    if "after" in cells:
        plan += [("free 1deg after open", seeds[:1], 1.0, 0.0, "open"),
                 ("free 1deg after same", seeds[:1], 1.0, 0.0, "same"),
                 ("free 0.1deg after same", seeds[:1], 0.1, 0.0, "same")]
    if "noisy" in cells:
        plan += [("noisy 1deg", seeds, 1.0, noise, "")]
    if "noisy_after" in cells:
        plan += [("noisy 1deg after open", seeds, 1.0, noise, "open")]
    rows = []
    for label, cell_seeds, amp, level, before in plan:
        row = _cell(label, sc, opts, gains, truth, cell_seeds, amp, level, before)
        rows.append({"options": tag, "gains": list(gains),
                     "truth": per_metric(truth), **row})
        print(f"{tag} {label}: done", file=sys.stderr, flush=True)
    if "trim" in cells:
        rows += _trim_rows(sc, opts, gains, tag, seeds[0])
    return rows


def _trim_rows(sc: Scenario, opts: IdentifyOptions, gains: tuple[float, ...], tag: str,
               seed: int) -> list[dict[str, Any]]:
    """Noise-free from trim at airspeeds around the scenario's (what the previous maneuver leaves),
    each against the truth linearized at that trim."""
    v0 = float(sc.flight["airspeed_m_s"])
    rows = []
    for ratio in TRIM_RATIOS:
        v = v0 * ratio
        truth = np.asarray(truth_at(Variant(_at_airspeed(sc, v)), gains, None)[0])
        for amp in (0.1, 0.5, 1.0):
            row = _cell(f"free {amp:g}deg V x{ratio:g}", sc, opts, gains, truth, [seed], amp,
                        0.0, "", v)
            rows.append({"options": tag, "gains": list(gains),
                         "truth": per_metric(truth), **row})
    return rows


def _at_airspeed(sc: Scenario, airspeed_m_s: float) -> Scenario:
    return scenario_with(sc, "flight", {"airspeed_m_s": airspeed_m_s},
                         f"airspeed={airspeed_m_s:g}")


def _table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'options':<26} {'cell':<24} {'n':>4} {'bias z %':>13} {'bias wn %':>13} "
            f"{'sd z %':>6} {'sig z %':>7} {'cov z':>5} {'cov wn':>6}")
    lines: list[str] = []
    z, w = METRIC_NAMES
    for r in rows:
        b, se = r["rel_bias"], r["rel_bias_se"]
        lines.append(
            f"{r['options'][:26]:<26} {r['cell']:<24} {r['maneuvers']:>4} "
            f"{bias_cell(b[z], se[z])} {bias_cell(b[w], se[w])} "
            f"{100 * r['rel_scatter'][z]:>6.2f} {100 * r['sigma_rel'][z]:>7.2f} "
            f"{100 * r['coverage_of_truth'][z]:>4.0f}% {100 * r['coverage_of_truth'][w]:>5.0f}%")
    return ruled_table(head, lines, "bias vs the linearized-loop truth (± standard error); free "
                       "1deg - free 0.1deg = airframe amplitude response; free 0.1deg = method; "
                       "noisy - free = noise-induced")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_fr_pair")
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--gains", type=float, nargs=2, default=None,
                    help="fixed gains (default: the truth's target gains)")
    ap.add_argument("--cells", default="free,after,trim,noisy,noisy_after")
    ap.add_argument("--options", action="append", default=[],
                    help="IdentifyOptions overrides 'key=value;key=value' (repeatable); the "
                         "scenario's own settings always run first")
    args = ap.parse_args(argv)
    sc = resolve_scenario(args.scenario)
    t0 = time.perf_counter()
    gains = (tuple(float(g) for g in args.gains) if args.gains is not None
             else tuple(float(g) for g in target_gains(Variant(sc))))
    cells = {c.strip() for c in args.cells.split(",")}
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    rows: list[dict[str, Any]] = []
    for extra in [{}, *(_parse_options(o) for o in args.options)]:
        rows += measure(sc, gains, extra, cells, seeds)
    print(json.dumps({"scenario": args.scenario, "gains": list(gains), "rows": rows,
                      "wall_s": time.perf_counter() - t0}))
    print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
