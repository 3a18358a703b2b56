"""``groundtune sitl``: run the built-in SITL as a MAVLink vehicle (= ``sitl_bridge serve``)."""

from __future__ import annotations

import argparse
from typing import Any

from sitl_bridge.server.cli import add_arguments, serve_command

__all__ = ["register"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sitl`` subcommand (options of :func:`sitl_bridge.server.cli.add_arguments`)."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "sitl", help="run the built-in SITL (Ultra Stick 120) as a MAVLink vehicle",
        description="Run the built-in SITL as a MAVLink 2 vehicle (system 1, component 1).")
    add_arguments(parser)
    parser.set_defaults(func=serve_command)
    return parser
