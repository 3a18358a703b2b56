"""Command-line options the two firmware physics servers share (condition, rate, start, seed)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from sitl_bridge.config import SimConfig
from sitl_bridge.scenario_sim import load_sim_setup

__all__ = ["add_common_arguments", "sim_config_from_args", "ARDUPILOT_PORT",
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
        # the simulator's reading of a scenario (sitl_bridge.scenario_sim); the firmware flies
        # the bare airframe: the SAS personality without the scenario's gains (they are the
        # firmware's parameters)
        config, _ = load_sim_setup(Path(args.scenario), autopilot="sas", with_gains=False)
        return dataclasses.replace(config, **overrides)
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
