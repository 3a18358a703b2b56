"""Command-line options the two firmware physics servers share (condition, rate, start, seed)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sitl_bridge.config import SimConfig

__all__ = ["add_common_arguments", "sim_config_from_args"]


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
