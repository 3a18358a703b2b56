"""tlog replay throughput: groundtune's reader (+ signal extraction) beside a bare pymavlink loop.

On the same file (a synthetic flight in the SITL mapping, ``--duration`` seconds at 50 Hz, or
``--file``), best of ``--repeat`` runs of:

- ``pymavlink recv_msg``: ``mavutil.mavlink_connection(FILE)`` and ``recv_msg()`` until None
  (decode only, pymavlink's own tlog reader);
- ``groundtune read``: :class:`groundtune.link.tlog.TlogReader` (decode + damage checks);
- ``groundtune read+signals``: the reader feeding :class:`groundtune.link.telemetry.Telemetry`,
  then every signal converted to SI (what ``groundtune replay`` does before identification).

Prints one JSON object, then a table. Never asserts timing.
Run: ``.venv/bin/python bench/tlog_replay.py [--duration 300] [--file F.tlog]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from groundtune.link._mav import mavutil
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.link.tlog import TlogReader
from groundtune.testing.synth import SynthConfig, write_synth_tlog


def bare_pymavlink(path: Path) -> int:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n = 0
    while conn.recv_msg() is not None:
        n += 1
    conn.close()
    return n


def groundtune_read(path: Path) -> int:
    return sum(1 for _ in TlogReader(path))


def groundtune_signals(path: Path) -> int:
    tel = Telemetry(load_profile("sitl"))
    n = 0
    for entry in TlogReader(path):
        tel.feed(entry.msg)
        n += 1
    tel.all_series()
    return n


def best_of(fn: Callable[[Path], int], path: Path, repeat: int) -> tuple[int, float]:
    best = float("inf")
    count = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = fn(path)
        best = min(best, time.perf_counter() - t0)
    return count, best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="synthetic flight [s]")
    parser.add_argument("--file", type=Path, default=None, help="use this tlog instead")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.file
        if path is None:
            path = Path(tmp) / "bench.tlog"
            cfg = SynthConfig(duration_s=args.duration, noise=1.0,
                              maneuvers=tuple((t, t + 10.0) for t in
                                              range(5, int(args.duration) - 12, 20)))
            write_synth_tlog(str(path), cfg)
        size = path.stat().st_size
        rows = {}
        for name, fn in (("pymavlink recv_msg", bare_pymavlink),
                         ("groundtune read", groundtune_read),
                         ("groundtune read+signals", groundtune_signals)):
            n, secs = best_of(fn, path, args.repeat)
            rows[name] = {"messages": n, "seconds": secs, "messages_per_s": n / secs,
                          "mb_per_s": size / secs / 1e6}
    report = {"file": str(args.file or "synthetic"), "bytes": size, "repeat": args.repeat,
              "results": rows}
    print(json.dumps(report))
    print(f"{'reader':<26}{'messages':>10}{'seconds':>10}{'msg/s':>12}{'MB/s':>8}")
    for name, r in rows.items():
        print(f"{name:<26}{r['messages']:>10}{r['seconds']:>10.3f}{r['messages_per_s']:>12.0f}"
              f"{r['mb_per_s']:>8.2f}")


if __name__ == "__main__":
    main()
