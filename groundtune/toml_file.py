"""Reading a TOML document (a scenario file) with one error for every way it can fail.

Shared by the ground station's scenario loader (``groundtune.session.scenario``) and the SITL's
reading of a scenario's simulator tables (``sitl_bridge.scenario_sim``); it depends on nothing
but :mod:`groundtune.errors`, so the SITL can use it without the ground station.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from groundtune.errors import ScenarioError

__all__ = ["read_toml"]


def read_toml(path: str | Path, what: str = "scenario") -> dict[str, Any]:
    """The parsed document at ``path``.

    Raises
    ------
    ScenarioError
        If the file cannot be read or is not valid TOML (named as ``what``).
    """
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise ScenarioError(f"cannot read {what} {p}: {err.strerror}") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{what} {p} is not valid TOML: {err}") from err
