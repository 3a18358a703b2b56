"""Command line of groundtune: one module per subcommand under :mod:`groundtune.commands`.

Each module in ``groundtune/commands/`` defines ``register(subparsers)``, which adds its parser
and sets ``func`` (a function of the parsed namespace returning the exit status). This module only
discovers them, parses, and turns a :class:`GroundtuneError` into one clear line and status 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from groundtune import commands
from groundtune.errors import GroundtuneError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="groundtune",
        description="Tune flight-control gains in flight by the Learn-to-Fly method "
        "(closed-loop LOES identification + Gauss-Newton on the gains).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"groundtune.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except GroundtuneError as err:
        print(f"groundtune: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("groundtune: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
