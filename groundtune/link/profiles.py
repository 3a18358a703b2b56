"""Load vehicle profiles (TOML data in ``groundtune/profiles/``, or any file)."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from groundtune.errors import ScenarioError
from groundtune.link.signal_map import VehicleProfile, profile_from_dict

__all__ = ["available_profiles", "load_profile"]


def available_profiles() -> list[str]:
    """Names of the profiles shipped with groundtune."""
    root = resources.files("groundtune") / "profiles"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_profile(name_or_path: str | Path) -> VehicleProfile:
    """A shipped profile by name (``"sitl"``, ``"ardupilot_plane"``, ``"px4_fixedwing"``) or a
    TOML file by path. Raises :class:`ScenarioError` naming the valid choices."""
    path = Path(name_or_path)
    if path.suffix == ".toml" and path.exists():
        text = path.read_text()
    else:
        names = available_profiles()
        if str(name_or_path) not in names:
            raise ScenarioError(
                f"unknown vehicle profile {str(name_or_path)!r}; valid: {', '.join(names)} "
                "or a path to a .toml file"
            )
        text = (resources.files("groundtune") / "profiles" / f"{name_or_path}.toml").read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"vehicle profile {name_or_path}: invalid TOML: {err}") from err
    return profile_from_dict(data)
