"""The ``serve`` subcommand (``python -m sitl_bridge serve`` and ``groundtune sitl``).

``register(subparsers)`` adds the parser and sets ``func``; :func:`run_server` is the same thing
for callers holding a :class:`ServerConfig`. The endpoint prints one line saying where it listens
(``sitl_bridge listening: udp=HOST:PORT target=HOST:PORT tcp=HOST:PORT speedup=...``) and exits
with status 0 on SIGINT/SIGTERM.

Signing key file: 32 raw bytes, or 64 hexadecimal characters, or any other text, whose SHA-256
is the key (MAVProxy's ``signing setup PASSPHRASE`` convention).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from groundtune.core.excitation import ExcitationSpec
from groundtune.errors import ScenarioError
from groundtune.signing_key import load_signing_key  # one loader: refuses a non-private file
from sitl_bridge.config import SimConfig
from sitl_bridge.scenario_sim import load_sim_setup
from sitl_bridge.server.server import ServerConfig, SitlServer, make_simulation

__all__ = ["register", "add_arguments", "run_server", "config_from_args", "load_signing_key",
           "main", "warm_up"]


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def _speedup(text: str) -> float:
    if text.lower() in ("max", "inf", "lockstep", "0"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"speedup must be a positive number or 'max'/0 (lock-step), got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"speedup must be > 0 or 'max', got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the serve options to ``parser``."""
    parser.add_argument("--udp", type=_host_port, metavar="HOST:PORT",
                        help="send UDP telemetry to HOST:PORT and answer whoever speaks "
                        "(default 127.0.0.1:14550 when --tcp is not given)")
    parser.add_argument("--udp-bind", type=_host_port, metavar="HOST:PORT",
                        help="local UDP address (default 127.0.0.1:0, or 0.0.0.0:0 when the "
                        "--udp target is not a loopback address)")
    parser.add_argument("--tcp", type=int, metavar="PORT",
                        help="also listen for TCP clients on 127.0.0.1:PORT (0: any free port)")
    parser.add_argument("--speedup", type=_speedup, default=1.0, metavar="N",
                        help="N x real time; 'max' or 0 = lock-step as fast as possible")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of all noise (default: the scenario's seeds.sim, else 0)")
    parser.add_argument("--scenario", type=Path, metavar="FILE",
                        help="scenario file (flight condition, noise, initial gains)")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="enable MAVLink 2 signing with this key file")
    parser.add_argument("--params", type=Path, metavar="FILE",
                        help="parameter file loaded at start (if it exists) and used by "
                        "MAV_CMD_PREFLIGHT_STORAGE")
    parser.add_argument("--save-params", type=Path, metavar="FILE",
                        help="write the parameter table to FILE on exit")
    parser.add_argument("--standin", action="store_true",
                        help="use the fast linear stand-in plant instead of the 6-DOF model")
    parser.add_argument("--autopilot", choices=("sas", "arduplane", "px4"), default=None,
                        help="autopilot personality (pitch loop and MAVLink dialect); default: "
                        "from the scenario's vehicle profile (ardupilot_plane -> arduplane, "
                        "px4_fixedwing -> px4), else sas")
    parser.add_argument("--autopilot-mode", default="", metavar="MODE",
                        help="starting flight mode (arduplane: FBWA, ACRO, MANUAL; px4: "
                        "STABILIZED, MANUAL)")
    parser.add_argument("--wait-for-reader", type=float, default=None, metavar="LEAD_S",
                        help="hold vehicle time while it is more than LEAD_S vehicle seconds "
                        "ahead of the ground station's read reports (NAMED_VALUE_INT GT_READ; "
                        "groundtune tune's built-in SITL; a real vehicle does not wait)")
    parser.add_argument("--headless", action="store_true",
                        help="no periodic status line (for scripts and CI)")


def register(subparsers: Any, name: str = "serve",
             help_text: str = "run the SITL as a MAVLink vehicle") -> argparse.ArgumentParser:
    """Add the serve subcommand (as ``name``) to an argparse subparsers object."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=help_text,
        description="Run the SITL as a MAVLink 2 vehicle (system 1, component 1).")
    add_arguments(parser)
    parser.set_defaults(func=serve_command)
    return parser


def config_from_args(args: argparse.Namespace) -> ServerConfig:
    """The ServerConfig of parsed serve options."""
    udp = args.udp
    if udp is None and args.tcp is None:
        udp = ("127.0.0.1", 14550)
    key = load_signing_key(args.signing_key) if args.signing_key is not None else None
    bind = args.udp_bind
    if bind is None:
        loopback = udp is None or udp[0].startswith("127.") or udp[0] == "localhost"
        bind = ("127.0.0.1", 0) if loopback else ("0.0.0.0", 0)
    return ServerConfig(udp_target=udp, udp_bind=bind,
                        tcp=("127.0.0.1", args.tcp) if args.tcp is not None else None,
                        speedup=args.speedup, seed=args.seed or 0, signing_key=key,
                        params_file=args.params, reader_lead_s=args.wait_for_reader)


def _sim_setup(path: Path | None, autopilot: str | None = None,
               mode: str = "") -> tuple[SimConfig | None, int]:
    """SimConfig and seed of the scenario file ``path`` (None, 0 without one, unless a
    personality is asked for). The personality is ``autopilot`` if given, else the one of the
    scenario's vehicle profile (``scenario_sim.PROFILE_AUTOPILOT``), else the SAS; the start
    values of the scenario's gains become its parameter values."""
    if path is None:
        return (SimConfig(autopilot=autopilot, autopilot_mode=mode) if autopilot else None), 0
    if not path.exists():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    return load_sim_setup(path, autopilot, mode)


def run_server(config: ServerConfig, *, sim_config: object | None = None, standin: bool = False,
               headless: bool = True, save_params: Path | None = None) -> int:
    """Run the endpoint in this thread until SIGINT/SIGTERM (or another thread's stop()).

    Returns
    -------
    int
        0 on a clean stop.
    """
    sim = make_simulation(sim_config, seed=config.seed, standin=standin)
    warm_up(sim)
    server = SitlServer(config, sim=sim)
    print(server.listening_line(), flush=True)
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, lambda *_: server.stop())
    status = None if headless else _status_printer(server)
    try:
        server.serve_forever()
    finally:
        if status is not None:
            status.set()
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if save_params is not None:
            server.params.save(save_params)
        server.close()
    held = "" if server.pace is None else (
        f", held {server.pace.held_s:.1f} s waiting for the reader "
        f"({server.pace.reports} read reports)")
    print(f"sitl_bridge stopped at vehicle time {server.vehicle_time_s:.3f} s after "
          f"{server.wall_elapsed_s:.1f} s{held} ({server.counters()})", flush=True)
    return 0


def warm_up(sim: Any) -> None:
    """Play an excitation on a copy of ``sim`` for one step, so that the first call of each
    costly path is made before the endpoint says it listens: the compiled airframe (numba,
    compiled after a fresh clone: ~50 s on a loaded machine) and the first excitation (its
    signal generator's first call blocked the loop, heartbeats included, for 3 s on a loaded
    machine: a ground station took that for a lost link)."""
    twin = copy.deepcopy(sim)
    twin.start_excitation(ExcitationSpec(shape="multisine", amplitude_rad=0.01, duration_s=10.0,
                                         f_min_hz=0.2, f_max_hz=2.0, sign_pair_gap_s=3.0))
    twin.advance(0.02)


def _status_printer(server: SitlServer) -> threading.Event:
    done = threading.Event()

    def loop() -> None:
        while not done.wait(10.0):
            print(f"sitl_bridge: t={server.vehicle_time_s:.1f}s {server.counters()}", flush=True)

    threading.Thread(target=loop, daemon=True).start()
    return done


def serve_command(args: argparse.Namespace) -> int:
    """``func`` of the serve subcommand (``--seed`` overrides the scenario's ``seeds.sim``)."""
    try:
        sim_config, seed = _sim_setup(args.scenario, args.autopilot, args.autopilot_mode)
    except ScenarioError as err:  # e.g. an unknown [sitl] key: one line, exit status 2
        print(f"sitl_bridge: error: {err}", file=sys.stderr, flush=True)
        return 2
    config = config_from_args(args)
    if args.seed is None:
        config = dataclasses.replace(config, seed=seed)
    return run_server(config, sim_config=sim_config, standin=args.standin,
                      headless=args.headless, save_params=args.save_params)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry: ``python -m sitl_bridge.server.cli [options]``."""
    parser = argparse.ArgumentParser(prog="sitl_bridge serve")
    add_arguments(parser)
    return serve_command(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
