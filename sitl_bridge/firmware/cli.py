"""The ``ardupilot-physics`` and ``px4-hil`` subcommands of ``python -m sitl_bridge``.

The servers are imported only when one of them runs; their shared options are
:mod:`sitl_bridge.firmware.options` (which imports neither server).
"""

from __future__ import annotations

import argparse
from typing import Any

from sitl_bridge.firmware.options import (
    ARDUPILOT_PORT,
    DEFAULT_HOME,
    PX4_PORT,
    add_common_arguments,
    parse_home,
)

__all__ = ["register"]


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
