"""The SITL's reading of a scenario: the flight condition, ``[sitl]`` and the start gains.

groundtune's scenario loader (``groundtune.session.scenario``) validates the whole file but
keeps the ``[sitl]`` table as plain numbers: the ground station's live path never imports
sitl_bridge. What the table means is decided here, where the simulator runs (the in-process
evaluation, the SITL process, ``groundtune sitl``): :func:`sim_config_from_tables` rejects an
unknown ``[sitl]`` key or an out-of-range value with a :class:`~groundtune.errors.ScenarioError`
naming the valid keys, and a tuned gain that is not one of the SITL's SAS parameters
(:data:`GAIN_FIELDS`). :func:`load_sim_setup` reads those tables from a scenario file for the
SITL process (the other tables are the ground station's and are not read here).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from groundtune.errors import ScenarioError
from groundtune.toml_file import read_toml
from sitl_bridge.config import SimConfig

__all__ = ["GAIN_FIELDS", "SITL_KEYS", "PROFILE_AUTOPILOT", "gain_fields",
           "sim_config_from_tables", "load_sim_setup"]

#: SITL parameter name -> the SimConfig field it sets (the SAS gains groundtune may tune).
GAIN_FIELDS: Mapping[str, str] = {"SAS_KALPHA": "k_alpha", "SAS_KQ": "k_q"}

#: The keys a scenario's ``[sitl]`` table may set (SimConfig fields but the flight condition,
#: the SAS gains, which come from the gains' start values, the sensor biases, and the autopilot
#: personality, which comes from the vehicle profile or the command line).
SITL_KEYS: frozenset[str] = frozenset(
    {f.name for f in dataclasses.fields(SimConfig)} - set(GAIN_FIELDS.values())
    - {"airspeed_m_s", "altitude_m", "sensor_biases", "autopilot", "autopilot_mode",
       "autopilot_params"})

#: The surrogate personality that speaks a ground-station vehicle profile's dialect.
PROFILE_AUTOPILOT: Mapping[str, str] = {"ardupilot_plane": "arduplane", "px4_fixedwing": "px4"}


def gain_fields(gains: Mapping[str, float]) -> dict[str, float]:
    """SimConfig fields of named SAS gains.

    Raises
    ------
    ScenarioError
        For a name that is not one of the SITL's SAS parameters.
    """
    unknown = sorted(set(gains) - set(GAIN_FIELDS))
    if unknown:
        raise ScenarioError(f"gain {unknown[0]!r} is not a SAS parameter of the SITL; valid: "
                            + ", ".join(GAIN_FIELDS))
    return {GAIN_FIELDS[name]: float(value) for name, value in gains.items()}


def sim_config_from_tables(flight: Mapping[str, Any], sitl: Mapping[str, Any],
                           start_gains: Mapping[str, float | None], source: str, *,
                           autopilot: str | None = None, autopilot_mode: str = "",
                           **overrides: Any) -> SimConfig:
    """The SITL set-up of a scenario: flight condition, ``[sitl]``, the gains' start values
    (``None``: the SITL's default) as the SAS gains or, for another ``autopilot`` personality
    (the argument, else ``[sitl] autopilot``, else the SAS; its start mode likewise),
    as its parameter values (those it has); then ``overrides`` (SimConfig fields).

    Raises
    ------
    ScenarioError
        For an unknown ``[sitl]`` key, a non-numeric or out-of-range value, or, with the SAS, a
        gain that is not a SAS parameter (all named with ``source``).
    """
    sitl = dict(sitl)
    table_autopilot = sitl.pop("autopilot", None)  # text keys: the personality, its start mode
    table_mode = sitl.pop("autopilot_mode", None)
    autopilot = autopilot or (str(table_autopilot) if table_autopilot else "sas")
    autopilot_mode = autopilot_mode or (str(table_mode) if table_mode else "")
    unknown = sorted(set(sitl) - SITL_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {unknown[0]!r} in [sitl]; valid keys: "
                            + ", ".join(sorted(SITL_KEYS)))
    values: dict[str, Any] = {k: v for k, v in flight.items()
                              if k in ("airspeed_m_s", "altitude_m")}
    for name, value in sitl.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{source}: [sitl] {name} = {value!r}: expected a number")
        values[name] = float(value)
    starts = {n: float(v) for n, v in start_gains.items() if v is not None}
    try:
        if autopilot == "sas":
            values.update(gain_fields(starts))
        else:
            values.update(autopilot=autopilot, autopilot_mode=autopilot_mode,
                          autopilot_params=_personality_params(autopilot, starts))
    except ScenarioError as err:
        raise ScenarioError(f"{source}: [gains] {err}") from err
    values.update(overrides)
    try:
        return SimConfig(**values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{source}: [sitl] {err}") from err


def _personality_params(autopilot: str, starts: Mapping[str, float]
                        ) -> tuple[tuple[str, float], ...]:
    """The start values of the gains the personality has (a personality forced on a scenario
    written for another keeps its own defaults for the rest)."""
    from sitl_bridge.personalities import get_personality

    names = {p.name for p in get_personality(autopilot).table}
    return tuple((n, v) for n, v in starts.items() if n in names)


def load_sim_setup(path: str | Path, autopilot: str | None = None,
                   autopilot_mode: str = "", *, with_gains: bool = True
                   ) -> tuple[SimConfig, int]:
    """The SimConfig and the ``[seeds] sim`` seed of a scenario file (for the SITL process).

    The personality is ``autopilot`` if given, else the one of the scenario's vehicle profile
    (:data:`PROFILE_AUTOPILOT`), else the SAS.

    Raises
    ------
    ScenarioError
        If the file cannot be read or parsed, or its SITL tables are invalid.
    """
    p = Path(path)
    raw = read_toml(p)
    gains = raw.get("gains", {})
    starts = ({str(n): g.get("start") for n, g in gains.items() if isinstance(g, Mapping)}
              if with_gains else {})  # without: the bare airframe (an external autopilot's)
    profile = str(raw.get("vehicle", {}).get("profile", "sitl"))
    sitl_table = raw.get("sitl", {})
    from_table = sitl_table.get("autopilot") if isinstance(sitl_table, Mapping) else None
    chosen = autopilot or from_table or PROFILE_AUTOPILOT.get(profile, "sas")
    config = sim_config_from_tables(raw.get("flight", {}), raw.get("sitl", {}), starts, p.name,
                                    autopilot=chosen, autopilot_mode=autopilot_mode)
    seed = raw.get("seeds", {}).get("sim", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{p.name}: [seeds] sim = {seed!r}: expected an integer >= 0")
    return config, seed
