"""The quick start under CPU load: does ``groundtune tune`` converge with busy processes beside it?

Issue 15, item 5: on a loaded 2-core machine the README's first command ended "NOT CONVERGED
(aborted): timeout in state exciting" because the session's deadlines, counted in vehicle time,
expired while the ground station itself was stalled. This benchmark runs the quick start
(``groundtune tune`` with no scenario argument: the built-in SITL at 20x and the paper
scenario) ``--runs`` times, each with ``--busy`` processes spinning ``while 1: pass`` beside it,
and counts the runs that converge. With ``--unloaded N`` it also runs N sessions without the
busy processes, side by side in the same run, as the reference.

Per run it reports the outcome, the reason, the maneuvers flown, the wall time, and from the
journal the slowest gain write (vehicle seconds from WriteGains to the last ParamConfirmed), and
whether the pre-session gains were restored when it did not converge. From the SITL's last line
(sitl.log): the vehicle seconds flown, the effective speedup (vehicle seconds per SITL wall
second) and the wall seconds its clock was held waiting for the ground station to read
(``--wait-for-reader``); and whether the ground station warned of telemetry loss.

Prints one JSON object, then a table. Never asserts.
Run: ``.venv/bin/python bench/stall.py [--runs 10] [--busy 2] [--unloaded 0] [--seed S]``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
GROUNDTUNE = [sys.executable, "-m", "groundtune"]
BUSY = [sys.executable, "-c", "while 1: pass"]


def _journal_figures(path: Path) -> dict[str, Any]:
    """The slowest gain write (vehicle seconds to its last confirmation), from the journal."""
    slowest, t_write = 0.0, None
    if not path.exists():
        return {"slowest_write_vehicle_s": None}
    for line in path.read_text().splitlines():
        rec = json.loads(line)
        ev = rec.get("event") or {}
        kind = ev.get("__type__")
        cmds = [c.get("__type__") for c in rec.get("commands", [])]
        if "WriteGains" in cmds or "RevertGains" in cmds:
            t_write = ev.get("t_s")
        if kind == "ParamConfirmed" and t_write is not None:
            slowest = max(slowest, float(ev["t_s"]) - float(t_write))
    return {"slowest_write_vehicle_s": round(slowest, 2)}


_STOPPED = re.compile(r"stopped at vehicle time ([0-9.]+) s after ([0-9.]+) s"
                      r"(?:, held ([0-9.]+) s)?")


def _sitl_figures(path: Path) -> dict[str, Any]:
    """Vehicle seconds, effective speedup and seconds held, from the SITL's stopped line."""
    found = _STOPPED.search(path.read_text()) if path.exists() else None
    if found is None:
        return {"vehicle_s": None, "speedup": None, "held_s": None}
    vehicle_s, wall_s, held = float(found[1]), float(found[2]), found[3]
    return {"vehicle_s": round(vehicle_s, 1),
            "speedup": round(vehicle_s / wall_s, 1) if wall_s > 0 else None,
            "held_s": float(held) if held is not None else None}


def run_once(seed: int | None, busy: int, out: Path) -> dict[str, Any]:
    """One quick-start session with ``busy`` spinning processes beside it."""
    spinners = [subprocess.Popen(BUSY) for _ in range(busy)]
    try:
        cmd = GROUNDTUNE + ["tune", "--out", str(out), "--json"]
        if seed is not None:
            cmd += ["--seed", str(seed)]
        t0 = time.monotonic()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
        wall = time.monotonic() - t0
    finally:
        for p in spinners:
            p.kill()
            p.wait()
    (out / "progress.txt").write_text(proc.stderr)
    try:
        outcome = json.loads(proc.stdout)
    except json.JSONDecodeError:
        last = proc.stderr.strip().splitlines()[-1:]
        outcome = {"state": "crashed", "converged": False,
                   "reason": last[0] if last else "no output"}
    return {"busy": busy, "exit": proc.returncode, "converged": bool(outcome.get("converged")),
            "state": outcome.get("state"), "reason": outcome.get("reason"),
            "restored": outcome.get("restored"),
            "excitations": outcome.get("excitations"), "wall_s": round(wall, 1),
            "loss_warned": "telemetry is losing" in proc.stderr,
            **_journal_figures(out / "journal.jsonl"), **_sitl_figures(out / "sitl.log")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="loaded runs (default 10)")
    ap.add_argument("--busy", type=int, default=2, help="busy processes beside each run")
    ap.add_argument("--unloaded", type=int, default=0, help="reference runs without load")
    ap.add_argument("--seed", type=int, default=None, help="SITL seed (default: the scenario's)")
    ap.add_argument("--keep-failed", type=Path, default=None, metavar="DIR",
                    help="copy the run directory of every run that did not converge here")
    args = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="gt_stall_") as tmp:
        plan = [0] * args.unloaded + [args.busy] * args.runs
        for i, busy in enumerate(plan):
            out = Path(tmp) / f"run{i + 1}"
            rows.append({"run": i + 1, **run_once(args.seed, busy, out)})
            if args.keep_failed is not None and not rows[-1]["converged"]:
                shutil.copytree(out, args.keep_failed / out.name, dirs_exist_ok=True)
            print(f"run {i + 1}/{len(plan)}: busy {busy}: {rows[-1]['state']} "
                  f"converged={rows[-1]['converged']} ({rows[-1]['reason']})", file=sys.stderr)
    loaded = [r for r in rows if r["busy"] == args.busy and args.busy > 0]
    free = [r for r in rows if r["busy"] == 0]
    result = {
        "bench": "stall", "busy_processes": args.busy, "seed": args.seed,
        "loaded": {"runs": len(loaded), "converged": sum(r["converged"] for r in loaded)},
        "unloaded": {"runs": len(free), "converged": sum(r["converged"] for r in free)},
        "runs": rows,
    }
    print(json.dumps(result, indent=2))
    print(f"\n{'run':>3} {'busy':>4} {'state':>8} {'conv':>5} {'man':>4} {'wall s':>7} "
          f"{'veh s':>7} {'x':>5} {'held s':>7} {'loss':>5} {'write s':>8} {'restored':>8}  "
          "reason")
    for r in rows:
        print(f"{r['run']:>3} {r['busy']:>4} {str(r['state']):>8} {str(r['converged']):>5} "
              f"{str(r['excitations']):>4} {r['wall_s']:>7} {str(r['vehicle_s']):>7} "
              f"{str(r['speedup']):>5} {str(r['held_s']):>7} {str(r['loss_warned']):>5} "
              f"{str(r['slowest_write_vehicle_s']):>8} {str(r['restored']):>8}  "
              f"{str(r['reason'])[:160]}")
    walls = sorted(r["wall_s"] for r in loaded)
    if walls:
        print(f"\nwall time per loaded session: median {walls[len(walls) // 2]} s, "
              f"min {walls[0]} s, max {walls[-1]} s")
    print(f"\nconverged under load: {result['loaded']['converged']}/{len(loaded)}"
          + (f"; without load: {result['unloaded']['converged']}/{len(free)}" if free else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
