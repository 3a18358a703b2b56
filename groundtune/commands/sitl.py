"""``groundtune sitl``: run the built-in SITL as a MAVLink vehicle (= ``sitl_bridge serve``)."""

from __future__ import annotations

import argparse
from typing import Any

from sitl_bridge.server import cli as serve_cli

__all__ = ["register"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sitl`` subcommand: the SITL's own ``serve`` command under another name."""
    return serve_cli.register(
        subparsers, name="sitl",
        help_text="run the built-in SITL (Ultra Stick 120) as a MAVLink vehicle")
