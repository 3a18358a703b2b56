"""Real-autopilot scenarios over MAVLink against the surrogate, judged by the measured truth.

For each seed, one ``groundtune tune --scenario S --seed N`` session (the same code path: the
built-in SITL subprocess serving the scenario's autopilot personality over UDP loopback,
RC_CHANNELS_OVERRIDE or MANUAL_CONTROL excitation, modes set and restored), then the
estimator-free truth at the final gains (:func:`groundtune.evaluation.attitude_truth.
measure_attitude_truth`: the noise-free, calm-air nonlinear loop's theta/theta_cmd measured with a
long periodic multisine and matched). Success = the tool declared convergence **and** the truth is
within every metric's threshold of its target. Prints one JSON object, then a table per scenario.
Never asserts anything.

Usage::

    python bench/autopilot_sessions.py [--scenarios arduplane_pitch,px4_pitch] [--seeds 1-10]
        [--speedup 5] [--out-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.seed_list import parse_seeds  # noqa: E402
from groundtune.errors import GroundtuneError
from groundtune.evaluation.attitude_truth import measure_attitude_truth
from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.scenario import builtin_scenario

_ROOT = Path(__file__).resolve().parents[1]


def one_session(name: str, seed: int, speedup: float, out: Path) -> dict[str, Any]:
    """Fly one session and judge it by the truth."""
    sc = builtin_scenario(name)
    wall = time.monotonic()
    opts = TuneOptions(scenario=sc, scenario_path=_ROOT / "scenarios" / f"{name}.toml",
                       out_dir=out / f"{name}-{seed}", speedup=speedup, seed=seed)
    try:
        summary = run_tune(opts, progress=lambda _s: None)
    except GroundtuneError as err:  # a session that could not run counts as a failure
        return {"scenario": name, "seed": seed, "converged": False, "truth_within": False,
                "success": False, "reason": f"{type(err).__name__}: {err}", "maneuvers": 0,
                "gains": {}, "identified": {}, "truth": {},
                "truth_rel_error": {m.name: float("nan") for m in sc.metrics},
                "truth_cost": float("nan"), "wall_s": time.monotonic() - wall}
    gains = dict(zip(summary.gain_names, summary.gains, strict=True))
    truth = measure_attitude_truth(sc, gains)
    values = {"zeta": truth.zeta, "omega_n_rad_s": truth.omega_n_rad_s}
    errors = {m.name: values[m.name] / m.target - 1.0 for m in sc.metrics}
    within = all(abs(errors[m.name]) <= m.threshold for m in sc.metrics)
    converged = bool(summary.outcome.converged)
    return {"scenario": name, "seed": seed, "converged": converged, "truth_within": within,
            "success": converged and within, "reason": summary.outcome.reason,
            "maneuvers": summary.outcome.excitations, "gains": gains,
            "identified": dict(zip(summary.metric_names, summary.metrics, strict=False)),
            "truth": values, "truth_rel_error": errors, "truth_cost": truth.cost_per_point,
            "wall_s": time.monotonic() - wall}


def _table(rows: list[dict[str, Any]]) -> str:
    lines = [f"{'seed':>4} {'conv':>5} {'truth ok':>8} {'man':>4} {'zeta err %':>10} "
             f"{'wn err %':>9}  gains"]
    for r in rows:
        e = r["truth_rel_error"]
        gains = ", ".join(f"{k}={v:.4f}" for k, v in r["gains"].items())
        lines.append(f"{r['seed']:>4} {r['converged']!s:>5} {r['truth_within']!s:>8} "
                     f"{r['maneuvers']:>4} {100 * e['zeta']:>+10.2f} "
                     f"{100 * e['omega_n_rad_s']:>+9.2f}  {gains}")
    ok = sum(r["success"] for r in rows)
    lines.append(f"success (converged and truth within threshold): {ok}/{len(rows)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="arduplane_pitch,px4_pitch")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--out-dir", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out_dir or Path(tempfile.mkdtemp(prefix="autopilot_sessions_"))
    results: dict[str, list[dict[str, Any]]] = {}
    for name in args.scenarios.split(","):
        results[name] = []
        for seed in parse_seeds(args.seeds):
            row = one_session(name, seed, args.speedup, out)
            results[name].append(row)
            print(f"# {name} seed {seed}: success {row['success']} ({row['wall_s']:.0f} s)",
                  file=sys.stderr, flush=True)
    summary = {n: {"success": sum(r["success"] for r in rows), "runs": len(rows)}
               for n, rows in results.items()}
    print(json.dumps({"summary": summary, "runs": results, "out_dir": str(out)}))
    for name, rows in results.items():
        print(f"\n{name}")
        print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
