"""Where the shipped scenarios are, and how a ``--scenario`` argument names one.

The top-level ``scenarios/`` folder is the single source; the build hook in ``setup.py`` copies
it into the wheel as ``groundtune/scenarios/``. :data:`SCENARIO_DIR` is that package copy in an
installed wheel, else the repository's folder (editable install, source tree).
:func:`resolve_scenario_path` lets ``NAME``, ``NAME.toml`` and ``scenarios/NAME.toml`` find a
shipped scenario from any folder that has no such file of its own.
"""

from __future__ import annotations

from pathlib import Path

from groundtune.errors import ScenarioError

__all__ = ["SCENARIO_DIR", "resolve_scenario_path"]


def _scenario_dir() -> Path:
    """The shipped scenarios: ``groundtune/scenarios/`` in an installed wheel (put there by the
    build hook in ``setup.py``), else the repository's top-level ``scenarios/`` (editable
    install or source tree). One source file either way."""
    packaged = Path(__file__).resolve().parents[1] / "scenarios"
    if any(packaged.glob("*.toml")):
        return packaged
    return Path(__file__).resolve().parents[2] / "scenarios"


SCENARIO_DIR = _scenario_dir()


def resolve_scenario_path(path: str | Path) -> Path:
    """``path`` if it is a file; else, for ``NAME``, ``NAME.toml`` or ``scenarios/NAME.toml``
    (the README's spelling) run from a folder without it, the shipped scenario of that name.

    Raises
    ------
    ScenarioError
        Neither exists; the message lists the shipped scenarios.
    """
    p = Path(path)
    if p.is_file():
        return p
    parts = p.parts
    if not p.is_absolute() and (len(parts) == 1 or (len(parts) == 2 and parts[0] == "scenarios")):
        shipped = SCENARIO_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
        if shipped.is_file():
            return shipped
    known = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.toml")))
    raise ScenarioError(f"cannot read scenario {str(p)!r}: the file does not exist (shipped "
                        f"scenarios, usable by name: {known})")
