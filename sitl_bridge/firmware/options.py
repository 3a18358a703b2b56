"""Command-line options the two firmware physics servers share (condition, rate, start, seed)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sitl_bridge.config import SimConfig

__all__ = ["add_common_arguments", "sim_config_from_args", "register", "ARDUPILOT_PORT",
           "PX4_PORT", "DEFAULT_HOME", "parse_home"]

ARDUPILOT_PORT = 9002
"""UDP port ArduPilot SITL sends its servo packets to (9002 + 10 × instance)."""
PX4_PORT = 4560
"""TCP port PX4's simulator_mavlink connects to (4560 + instance)."""
DEFAULT_HOME: tuple[float, float] = (47.397742, 8.545594)
"""PX4's default SITL home (latitude, longitude [deg])."""


def sim_config_from_args(args: argparse.Namespace) -> SimConfig:
    """The SimConfig of ``--scenario`` (or the defaults) with the condition overrides."""
    overrides: dict[str, Any] = {}
    if args.airspeed is not None:
        overrides["airspeed_m_s"] = args.airspeed
    if args.altitude is not None:
        overrides["altitude_m"] = args.altitude
    if args.turbulence is not None:
        overrides["turbulence_w20_m_s"] = args.turbulence
    if args.scenario:
        # the one scenario loader sitl_bridge may reach (tests/meta/test_truth_independence)
        from sitl_bridge.server.cli import _scenario

        scenario = _scenario(Path(args.scenario))
        if scenario is not None:
            return scenario.sim_config(**overrides)  # type: ignore[no-any-return]
    return SimConfig(**overrides)


def add_common_arguments(p: argparse.ArgumentParser, *, default_port: int,
                         default_rate: float, default_start: str) -> None:
    """Options both firmware servers share (condition, rate, start, noise, seed)."""
    p.add_argument("--bind", default="127.0.0.1", help="local address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=default_port,
                   help=f"local port (default {default_port}; 0: any free port)")
    p.add_argument("--scenario", help="scenario TOML: flight condition, noise scale, turbulence")
    p.add_argument("--airspeed", type=float, help="trim true airspeed [m/s] (overrides)")
    p.add_argument("--altitude", type=float, help="trim altitude [m] (overrides)")
    p.add_argument("--turbulence", type=float, help="Dryden W20 [m/s] (overrides)")
    p.add_argument("--rate", type=float, default=default_rate,
                   help=f"physics steps per second of physics time (default {default_rate:g})")
    p.add_argument("--start", choices=("air", "ground"), default=default_start,
                   help=f"start trimmed in the air or at rest on the ground (default "
                   f"{default_start})")
    p.add_argument("--heading", type=float, default=0.0, help="initial heading [deg]")
    p.add_argument("--seed", type=int, default=0, help="seeds noise and turbulence")
    p.add_argument("--no-mechanical-trim", action="store_true",
                   help="zero elevator output = zero deflection (default: the model's trim)")


def parse_home(text: str) -> tuple[float, float]:
    """``LAT,LON`` in degrees (argparse type)."""
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    return lat, lon


def _run_ardupilot(args: argparse.Namespace) -> int:
    from sitl_bridge.firmware.ardupilot_server import run

    return run(args)


def _run_px4(args: argparse.Namespace) -> int:
    from sitl_bridge.firmware.px4_server import run

    return run(args)


def register(sub: Any) -> None:
    """Add ``ardupilot-physics`` and ``px4-hil`` to an argparse subparsers object (the servers
    themselves are imported only when one of them runs)."""
    p = sub.add_parser("ardupilot-physics", help="the airframe as ArduPilot SITL's JSON physics",
                       description="The Ultra Stick 120 as ArduPlane SITL's physics over the "
                       "JSON interface (UDP, lock-step).")
    add_common_arguments(p, default_port=ARDUPILOT_PORT, default_rate=400.0, default_start="air")
    p.add_argument("--defaults", help="comma-separated .parm files for the servo mapping "
                   "(default: the shipped arduplane_ultrastick120.parm)")
    p.add_argument("--noise", action="store_true",
                   help="add the project's sensor noise (× the scenario's noise_scale)")
    p.add_argument("--print-defaults", action="store_true",
                   help="print the path of the shipped defaults file and exit")
    p.set_defaults(func=_run_ardupilot)
    p = sub.add_parser("px4-hil", help="the airframe as PX4 SITL's HIL simulator (TCP 4560)",
                       description="The Ultra Stick 120 as PX4 SITL's simulator over "
                       "simulator_mavlink's HIL messages (TCP, lock-step on time_usec).")
    add_common_arguments(p, default_port=PX4_PORT, default_rate=250.0, default_start="ground")
    p.add_argument("--home", type=parse_home, default=DEFAULT_HOME, metavar="LAT,LON",
                   help=f"position origin [deg] (default {DEFAULT_HOME[0]},{DEFAULT_HOME[1]})")
    p.add_argument("--gps-rate", type=float, default=10.0, help="HIL_GPS rate [Hz] (default 10)")
    p.add_argument("--boot-speedup", type=float, default=1.0,
                   help="pace (x real time) of the steps before PX4's first answer (default 1)")
    p.set_defaults(func=_run_px4)
