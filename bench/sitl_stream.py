"""Benchmark: real-time factor of the SITL streaming all telemetry at 50 Hz to a pymavlink reader,
and the highest message rate a pymavlink reader on loopback receives without loss.

Side by side in one run (absolute times on shared machines are noisy):

1. ``sim_only``: the Simulation advanced in 20 ms steps, no MAVLink at all (the ceiling);
2. ``stream_50hz``: the endpoint in lock-step (as fast as possible), 10 streams at 50 Hz +
   HEARTBEAT (≈ 501 messages per vehicle second), a pymavlink ``udpin`` reader in another
   process counting what arrives (loss from the MAVLink sequence numbers);
3. ``rate_sweep``: the fast stand-in plant at N× real time with the same streams, N increasing:
   sent and received messages per wall second; the maximum sustainable rate is the highest
   received rate with < 1 % loss and the requested speed reached.

Usage: ``.venv/bin/python bench/sitl_stream.py [--vehicle-s 60] [--quick]``. Prints a JSON
object and a table. Never asserts timing.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import time
from multiprocessing.connection import Connection
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from sitl_bridge.server.server import ServerConfig, SitlServer, make_simulation  # noqa: E402

ALL_50HZ = {30: 50.0, 105: 50.0, 26: 50.0, 11020: 50.0, 65: 50.0, 36: 50.0, 74: 50.0, 1: 50.0,
            2: 50.0, 252: 50.0, 0: 1.0}
MSGS_PER_VEHICLE_S = sum(ALL_50HZ.values())


def reader(port_out: Connection, stop: Any, tcp_port: int = 0) -> None:
    """pymavlink reader (udpin, or a TCP client of ``tcp_port``): counts messages and sequence
    gaps until ``stop`` and idle."""
    from pymavlink import mavutil

    if tcp_port:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp_port}", dialect="ardupilotmega")
        port_out.send(tcp_port)
    else:
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", dialect="ardupilotmega")
        conn.port.setsockopt(mavutil.socket.SOL_SOCKET, mavutil.socket.SO_RCVBUF, 1 << 22)
        port_out.send(conn.port.getsockname()[1])
    count = lost = 0
    last_seq: int | None = None
    idle_since = time.monotonic()
    while True:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            if stop.is_set() and time.monotonic() - idle_since > 0.5:
                break
            continue
        idle_since = time.monotonic()
        if msg.get_type() == "BAD_DATA":
            continue
        seq = msg.get_seq()
        if last_seq is not None:
            lost += (seq - last_seq - 1) % 256
        last_seq = seq
        count += 1
    port_out.send((count, lost))


def sim_only(vehicle_s: float, standin: bool) -> float:
    """Real-time factor of the bare simulation."""
    sim = make_simulation(seed=1, standin=standin)
    sim.advance(0.02)  # compile any JIT before timing
    steps = int(round(vehicle_s / 0.02))
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.advance(0.02)
    return vehicle_s / (time.perf_counter() - t0)


def streamed(vehicle_s: float, speedup: float, standin: bool,
             rates: dict[int, float], tcp: bool = False) -> dict[str, float]:
    """Serve ``vehicle_s`` of vehicle time to a reader process; RTF, rates and loss."""
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    stop = ctx.Event()
    sim = make_simulation(seed=1, standin=standin)
    if tcp:
        server = SitlServer(ServerConfig(udp_target=None, tcp=("127.0.0.1", 0), speedup=speedup,
                                         rates_hz=rates), sim=sim)
        assert server.tcp_address is not None
        proc = ctx.Process(target=reader, args=(there, stop, server.tcp_address[1]), daemon=True)
        proc.start()
        here.recv()
    else:
        proc = ctx.Process(target=reader, args=(there, stop), daemon=True)
        proc.start()
        port = here.recv()
        server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=speedup,
                                         rates_hz=rates), sim=sim)
    sim.advance(0.02)  # compile any JIT before timing
    thread = server.start()
    while tcp and not server.tcp_clients and thread.is_alive():
        time.sleep(0.001)
    t0, vt0 = time.perf_counter(), server.vehicle_time_s
    while server.vehicle_time_s < vt0 + vehicle_s and thread.is_alive():
        time.sleep(0.01)
    wall = time.perf_counter() - t0
    vt = server.vehicle_time_s - vt0
    server.stop()
    sent = server.counters()["tx_sent"]
    server.close()
    stop.set()
    received, lost = here.recv()
    proc.join(5)
    return {"requested_speedup": speedup, "transport": "tcp" if tcp else "udp",
            "rtf": vt / wall, "vehicle_s": vt, "wall_s": wall,
            "sent": sent, "received": received, "lost": lost,
            "sent_per_s": sent / wall, "received_per_s": received / wall,
            "loss_fraction": 1.0 - received / sent if sent else math.nan}


def sweep(wall_s: float, factors: list[float]) -> list[dict[str, float]]:
    """Paced-clock sweep on the stand-in (about ``wall_s`` wall seconds per factor)."""
    return [streamed(wall_s * factor, factor, True, ALL_50HZ) for factor in factors]


def median_run(repeats: int, vehicle_s: float, standin: bool) -> dict[str, float]:
    """The lock-step run with the median real-time factor of ``repeats``."""
    runs = sorted((streamed(vehicle_s, math.inf, standin, ALL_50HZ) for _ in range(repeats)),
                  key=lambda r: r["rtf"])
    return runs[len(runs) // 2]


def sustainable(rows: list[dict[str, float]]) -> float:
    """Highest received rate [msg/s] of the runs with < 1 % loss that reached their speed."""
    ok = [r["received_per_s"] for r in rows if r["loss_fraction"] < 0.01
          and (math.isinf(r["requested_speedup"]) or r["rtf"] >= 0.95 * r["requested_speedup"])]
    return max(ok, default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle-s", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3, help="lock-step runs (median kept)")
    parser.add_argument("--quick", action="store_true", help="shorter runs, one repeat")
    args = parser.parse_args()
    vs = 15.0 if args.quick else args.vehicle_s
    reps = 1 if args.quick else args.repeats
    sims = sorted(sim_only(vs, False) for _ in range(reps))
    result: dict[str, Any] = {
        "messages_per_vehicle_s": MSGS_PER_VEHICLE_S,
        "sim_only_rtf": {"simulation": sims[len(sims) // 2], "standin": sim_only(vs, True)},
        "stream_50hz": {"simulation": median_run(reps, vs, False),
                        "standin": median_run(reps, vs, True),
                        "simulation_tcp": streamed(vs, math.inf, False, ALL_50HZ, tcp=True)},
    }
    rows = sweep(0.5 if args.quick else 1.0, [50.0, 100.0, 150.0, 200.0, 300.0])
    result["rate_sweep"] = rows
    best = sustainable(rows + list(result["stream_50hz"].values()))
    result["max_sustainable_msgs_per_s"] = best
    print(json.dumps(result, indent=1, default=float))
    print()
    print(f"{'case':34s} {'RTF':>8s} {'sent/s':>9s} {'recv/s':>9s} {'loss':>7s}")
    for name, rtf in result["sim_only_rtf"].items():
        print(f"{'sim only (' + name + ')':34s} {rtf:8.1f}")
    for name, row in result["stream_50hz"].items():
        print(f"{'lock-step, 50 Hz (' + name + ')':34s} {row['rtf']:8.1f} "
              f"{row['sent_per_s']:9.0f} {row['received_per_s']:9.0f} "
              f"{100 * row['loss_fraction']:6.2f}%")
    for row in rows:
        label = f"stand-in at {row['requested_speedup']:g}x"
        print(f"{label:34s} {row['rtf']:8.1f} {row['sent_per_s']:9.0f} "
              f"{row['received_per_s']:9.0f} {100 * row['loss_fraction']:6.2f}%")
    print(f"max sustainable message rate (loss < 1 %, speed reached): {best:.0f} msg/s")


if __name__ == "__main__":
    main()
