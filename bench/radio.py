"""Radio link budget: planned and measured telemetry bandwidth with and without ``--link-budget``.

A SITL server (the quick start's scenario, ``paper_fr_pair``, ``--speedup`` times real time)
sends its telemetry through a :class:`groundtune.testing.relay.FaultRelay` limited to
``--radio`` bytes/s (a 57 600-baud radio carries about 5 kB/s) to a ground
:class:`groundtune.link.connection.Connection`. Two cases, in one run, side by side:

- ``default``: the profile's streams (``streams_hz``, as ``groundtune tune`` requests them);
- ``budget``: the plan of :func:`groundtune.link.link_budget.plan_link` for ``--budget`` bit/s.

For each: the planned bytes per wall second (MAVLink 2 sizes from pymavlink, an upper bound;
HEARTBEAT, SYS_STATUS and SYSTEM_TIME at 1 Hz added), the measured bytes per wall second that
reached the ground station (after ``--settle`` s), the packet loss from sequence gaps, how late
the samples arrived (median of the last window of :class:`~groundtune.session.link_health.
LinkMonitor`: the radio's queue), and the relay's overflow drops (counted from the start, the
settle period included). Prints one JSON
object, then a table. Never asserts.

Run: ``.venv/bin/python bench/radio.py [--radio 6000] [--budget 40000] [--seconds 8]
[--speedup 1]``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from groundtune.evaluation.sim_setup import sim_config
from groundtune.link.connection import Connection
from groundtune.link.link_budget import message_bytes, plan_link, unused_signals
from groundtune.link.profiles import load_profile
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.link_health import LinkMonitor
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

SCENARIO = SCENARIO_DIR / "paper_fr_pair.toml"
ALWAYS_HZ = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "SYSTEM_TIME": 1.0}  # not planned, still sent


def _planned(rates_hz: dict[str, float], speedup: float) -> float:
    rates = dict(ALWAYS_HZ, **rates_hz)
    return speedup * sum(r * message_bytes(m) for m, r in rates.items() if r > 0)


def _measure(rates_hz: dict[str, float], args: argparse.Namespace) -> dict[str, Any]:
    radio = Faults(bandwidth_bytes_s=args.radio)
    relay = FaultRelay(("127.0.0.1", free_udp_port()), to_target=radio, from_target=radio)
    sim = make_simulation(sim_config(load_scenario(SCENARIO)), seed=1)
    server = SitlServer(ServerConfig(udp_target=relay.address, speedup=args.speedup, seed=1),
                        sim=sim)
    server.start()
    relay.target = server.udp_address  # type: ignore[assignment]
    relay.start()
    said: list[str] = []
    try:
        with Connection(f"udpout:{relay.address[0]}:{relay.address[1]}") as conn:
            conn.wait_vehicle(timeout_s=15.0)
            conn.request_streams(rates_hz)
            conn.pump(args.settle)
            monitor = LinkMonitor(said.append, None, window_packets=200, grace_s=0.0,
                                  clock_rate=args.speedup)
            got = {"bytes": 0}

            def count(msg: Any) -> None:
                got["bytes"] += len(msg.get_msgbuf())

            conn.add_listener(count)
            conn.add_listener(monitor.feed)
            t0 = time.monotonic()
            conn.pump(args.seconds)
            wall = time.monotonic() - t0
        return {"measured_bytes_s": got["bytes"] / wall, "loss": monitor.loss,
                "late_s": monitor.late_s[-1] if monitor.late_s else None,
                "relay_overflow": relay.stats["down"].overflow, "warning": said[0] if said else ""}
    finally:
        relay.stop()
        server.stop()
        server.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--radio", type=float, default=6000.0, help="relay limit [bytes/s]")
    ap.add_argument("--budget", type=float, default=40000.0, help="--link-budget [bit/s]")
    ap.add_argument("--seconds", type=float, default=8.0, help="wall seconds measured")
    ap.add_argument("--settle", type=float, default=2.0, help="wall seconds before measuring")
    ap.add_argument("--speedup", type=float, default=1.0, help="SITL clock, x real time")
    args = ap.parse_args()
    profile = load_profile("sitl")
    opts = load_scenario(SCENARIO).identify_options()
    plan = plan_link(profile, opts.band_hz, args.budget, speedup=args.speedup,
                     unused=unused_signals(opts.method, opts.channels))
    cases = {"default": dict(profile.streams_hz), "budget": plan.rates_hz()}
    out: dict[str, Any] = {"radio_bytes_s": args.radio, "budget_bps": args.budget,
                           "speedup": args.speedup, "seconds": args.seconds, "cases": {}}
    for name, rates in cases.items():
        row = {"planned_bytes_s": _planned(rates, args.speedup), **_measure(rates, args)}
        out["cases"][name] = row
    print(json.dumps(out, indent=2))
    print(f"\n{'case':<8} {'planned B/s':>12} {'measured B/s':>13} {'loss':>6} {'late s':>7} "
          f"{'relay drops':>12}  warning")
    for name, r in out["cases"].items():
        late = f"{r['late_s']:7.2f}" if r["late_s"] is not None else f"{'-':>7}"
        print(f"{name:<8} {r['planned_bytes_s']:12.0f} {r['measured_bytes_s']:13.0f} "
              f"{r['loss']:6.1%} {late} {r['relay_overflow']:12d}  {r['warning'][:60]}")


if __name__ == "__main__":
    main()
