"""Live sessions over a lossy radio: 20 % loss each way, duplicates, reordering and one 3-s cut.

Issue 15's loss criterion. For each seed: a SITL server in this process (the quick start's
scenario, ``scenarios/paper_fr_pair.toml``, at ``--speedup``, noise seed = the seed) behind a
:class:`groundtune.testing.relay.FaultRelay` that drops ``--drop`` of the datagrams in each
direction, duplicates ``--duplicate``, holds ``--reorder`` of them back 50 ms (later ones
overtake them), delays every one by 0–20 ms, and cuts the link completely once for ``--cut-s``
wall seconds at a seeded time between 10 and 40 wall seconds after the start. The ground station
is a separate ``groundtune tune --connect`` process, as an operator would run it.

Each session is judged by the estimator-free truth at the gains the vehicle flies at the end
(read from the simulation, not from the link): success = the session converged and
:func:`groundtune.evaluation.targets.truth_at` is within the thresholds of both targets. Also
printed: how it ended (state, reason), maneuvers and excitations flown, windows re-flown (an
excitation refused, an estimate that failed or was rejected), the relay's counters.

A 3-s cut in wall time is harsher on the data than the same cut on a real radio at real time
(it removes ``3 x speedup`` vehicle seconds) and the same for the ground station's link timeout.

Prints one JSON object, then a table. Never asserts.
Run: ``.venv/bin/python bench/radio_loss.py [--seeds 1-10] [--speedup 5] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.seed_list import parse_seeds  # noqa: E402
from groundtune.evaluation.run_record import within
from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.targets import truth_at, truth_hold
from groundtune.evaluation.variants import variant
from groundtune.protocol import session as ses
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

SCENARIO = SCENARIO_DIR / "paper_fr_pair.toml"


@dataclass(frozen=True)
class Radio:
    """The lossy link of every seed (each direction alike)."""

    drop: float = 0.2
    duplicate: float = 0.05
    reorder: float = 0.1
    delay_s: tuple[float, float] = (0.0, 0.02)
    cut_s: float = 3.0

    def faults(self, cut_at_s: float) -> Faults:
        return Faults(drop=self.drop, duplicate=self.duplicate, reorder=self.reorder,
                      reorder_s=0.05, delay_s=self.delay_s, cuts=((cut_at_s, self.cut_s),))


@dataclass(frozen=True)
class SeedResult:
    """One session through the lossy relay."""

    seed: int
    state: str
    reason: str
    converged: bool
    success: bool
    truth: tuple[float, ...]
    vehicle_gains: tuple[float, float]
    maneuvers_used: int
    excitations: int
    reflown: int
    reflown_why: tuple[str, ...]
    link_lost: bool
    cut_at_s: float
    relay: dict[str, Any]
    wall_s: float


def _tune(url: str, out: Path, speedup: float) -> subprocess.CompletedProcess[bytes]:
    cmd = [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario",
           str(SCENARIO), "--out", str(out), "--no-rrd", "--json", "--speedup", f"{speedup:g}"]
    env = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")
    return subprocess.run(cmd, capture_output=True, env=env, timeout=1800, check=False)


def _reflown(journal: Path) -> tuple[int, tuple[str, ...], bool]:
    """Windows flown again and why (from the journal), and whether the link was lost."""
    why: list[str] = []
    lost = False
    for entry in read_journal(journal).entries:
        ev = entry.event
        lost |= isinstance(ev, ses.LinkLost)
        if isinstance(ev, ses.ExcitationRefused):
            why.append(f"excitation refused: {ev.reason}")
        elif isinstance(ev, ses.EstimateFailed):
            why.append(f"m{ev.maneuver + 1} failed: {ev.reason}")
        for cmd in entry.commands:
            if isinstance(cmd, ses.Rejected):
                why.append(f"m{cmd.maneuver + 1} rejected: {'; '.join(cmd.reasons)}")
    starts = [c for e in read_journal(journal).entries for c in e.commands
              if isinstance(c, ses.StartExcitation)]
    return sum(c.attempt > 1 for c in starts), tuple(why), lost


def run_seed(seed: int, radio: Radio, speedup: float, work: Path) -> SeedResult:
    """Fly one session of ``seed`` through the lossy relay; judge it by the truth."""
    scenario = load_scenario(SCENARIO)
    cut_at = random.Random(seed).uniform(10.0, 40.0)
    link = radio.faults(cut_at)
    relay = FaultRelay(("127.0.0.1", 9), to_target=link, from_target=link, seed=seed,
                       max_lifetime_s=1800.0, max_packets=5_000_000)
    sim = make_simulation(sim_config(scenario), seed=seed)
    server = SitlServer(ServerConfig(udp_target=relay.address, speedup=speedup, seed=seed),
                        sim=sim)
    server.start()
    relay.target = server.udp_address  # type: ignore[assignment]
    relay.start()
    t0 = time.monotonic()
    run = work / f"seed{seed}"
    try:
        proc = _tune(f"udpout:{relay.address[0]}:{relay.address[1]}", run, speedup)
        if run.exists():
            (run / "tune.out").write_bytes(proc.stderr)  # the progress lines
        k_alpha, k_q = (float(g) for g in server.sim.gains)
    finally:
        relay.stop()
        server.stop()
        server.close()
    wall = time.monotonic() - t0
    try:
        summary = json.loads(proc.stdout.decode())
    except json.JSONDecodeError:
        summary = {"state": "crashed", "reason": proc.stderr.decode()[-300:], "converged": False,
                   "maneuvers_used": 0, "excitations": 0}
    setup = variant(scenario)
    metrics, _, _ = truth_at(setup, (k_alpha, k_q), truth_hold(setup))
    targets = [m.target for m in scenario.metrics]
    thresholds = [m.threshold for m in scenario.metrics]
    converged = bool(summary["converged"])
    journal = run / "journal.jsonl"
    reflown, why, lost = _reflown(journal) if journal.exists() else (0, (), False)
    return SeedResult(
        seed=seed, state=str(summary["state"]), reason=str(summary["reason"]),
        converged=converged, success=converged and within(metrics, targets, thresholds),
        truth=tuple(round(float(m), 4) for m in metrics), vehicle_gains=(k_alpha, k_q),
        maneuvers_used=int(summary["maneuvers_used"]), excitations=int(summary["excitations"]),
        reflown=reflown, reflown_why=why, link_lost=lost, cut_at_s=round(cut_at, 1),
        relay={**{k: asdict(v) for k, v in relay.stats.items()},
               "socket_drops": relay.socket_drops}, wall_s=round(wall, 1))


def format_table(results: list[SeedResult]) -> str:
    lines = [f"{'seed':>4} {'ending':<28} {'truth ok':>8} {'maneuvers':>9} {'excit.':>6} "
             f"{'re-flown':>8} {'zeta':>6} {'wn':>6}  reason"]
    for r in results:
        ending = f"{r.state}{' converged' if r.converged else ''}"
        z, w = (r.truth + (float("nan"), float("nan")))[:2]
        lines.append(f"{r.seed:>4} {ending:<28} {'yes' if r.success else 'no':>8} "
                     f"{r.maneuvers_used:>9} {r.excitations:>6} {r.reflown:>8} {z:6.3f} {w:6.3f}"
                     f"  {r.reason[:70]}")
    done = sum(r.state == "done" for r in results)
    ok = sum(r.success for r in results)
    lines.append(f"{done}/{len(results)} sessions completed, {ok}/{len(results)} succeeded by "
                 f"the truth; {sum(r.reflown for r in results)} windows re-flown, "
                 f"{sum(r.link_lost for r in results)} link losses")
    for r in results:
        lines += [f"  seed {r.seed}: {w[:110]}" for w in r.reflown_why]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1-10", help="e.g. 1-10 or 3,7")
    ap.add_argument("--speedup", type=float, default=5.0, help="SITL clock, x real time")
    ap.add_argument("--drop", type=float, default=0.2)
    ap.add_argument("--duplicate", type=float, default=0.05)
    ap.add_argument("--reorder", type=float, default=0.1)
    ap.add_argument("--cut-s", type=float, default=3.0, help="one cut this long [s wall]")
    ap.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    args = ap.parse_args()
    radio = Radio(drop=args.drop, duplicate=args.duplicate, reorder=args.reorder,
                  cut_s=args.cut_s)
    results = []
    with tempfile.TemporaryDirectory(prefix="radio-loss-") as tmp:
        work = args.out if args.out is not None else Path(tmp)
        for seed in parse_seeds(args.seeds):
            res = run_seed(seed, radio, args.speedup, work)
            print(f"  seed {seed}: {res.state} {res.reason[:60]} (truth ok: {res.success}, "
                  f"{res.wall_s:.0f} s)", file=sys.stderr, flush=True)
            results.append(res)
    print(json.dumps({"scenario": SCENARIO.name, "speedup": args.speedup, "radio": asdict(radio),
                      "seeds": [asdict(r) for r in results]}, indent=1))
    print(format_table(results))


if __name__ == "__main__":
    main()
