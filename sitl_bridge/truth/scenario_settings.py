"""What the truth needs from a scenario file: band, flight condition, FCS, amplitude, gains.

Reads the scenario TOML directly (``tomllib``) so that the truth depends on no part of the
ground station: ``[identification] band_hz``, ``[flight]``, ``[sitl]`` (SimConfig fields),
``[excitation] amplitude_deg``, ``[gains.NAME] start`` and ``[metrics.NAME] target``; or the
same from the scenario table in a session journal's header
(:func:`truth_settings_from_journal`). The ground station's own loader
(``groundtune.session.scenario``) validates the full file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig

__all__ = ["TruthSettings", "truth_settings", "truth_settings_from_journal",
           "truth_settings_from_raw", "SAS_CONFIG_FIELDS"]

SAS_CONFIG_FIELDS: dict[str, str] = {"SAS_KALPHA": "k_alpha", "SAS_KQ": "k_q"}


@dataclass(frozen=True)
class TruthSettings:
    """The scenario's truth settings.

    Attributes
    ----------
    source : the file read.
    band_hz : the identification band [Hz].
    config : flight condition and ``[sitl]`` set-up, SAS gains at their start values.
    amplitude_rad : the excitation's peak stick [rad].
    start_gains : (name, start value) of every tuned gain.
    targets : (metric name, target) of every metric.
    """

    source: str
    band_hz: tuple[float, float]
    config: SimConfig
    amplitude_rad: float
    start_gains: tuple[tuple[str, float], ...]
    targets: tuple[tuple[str, float], ...]


def _table(raw: dict[str, Any], name: str, source: str) -> dict[str, Any]:
    value = raw.get(name, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{source}: [{name}] must be a table, got {value!r}")
    return value


def truth_settings(path: str | Path) -> TruthSettings:
    """Read the truth settings of the scenario at ``path``."""
    source = str(path)
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ScenarioError(f"cannot read scenario {source!r}: {err}") from err
    return truth_settings_from_raw(raw, source)


def truth_settings_from_journal(path: str | Path) -> TruthSettings:
    """The truth settings of the scenario a session flew, from its journal's header line.

    The header (first line, JSON) holds the scenario's TOML table under
    ``data.scenario.raw`` (``groundtune.session.journal``); read here as plain JSON.
    """
    source = str(path)
    try:
        with Path(path).open(encoding="utf-8") as fh:
            header = json.loads(fh.readline())
        scenario = header["data"]["scenario"]
        raw, name = scenario["raw"], scenario.get("source", "?")
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ScenarioError(f"cannot read the scenario from journal {source!r}: {err}") from err
    if not isinstance(raw, dict):
        raise ScenarioError(f"journal {source!r}: the header's scenario is not a table")
    return truth_settings_from_raw(raw, f"journal {source} (scenario {name})")


def truth_settings_from_raw(raw: dict[str, Any], source: str) -> TruthSettings:
    """The truth settings of a parsed scenario table (``source`` names it in errors)."""
    ident = _table(raw, "identification", source)
    band = ident.get("band_hz", [0.1, 2.0])
    if not (isinstance(band, list) and len(band) == 2):
        raise ScenarioError(f"{source}: [identification] band_hz must be [f_min, f_max], "
                            f"got {band!r}")
    flight = _table(raw, "flight", source)
    values: dict[str, Any] = {k: flight[k] for k in ("airspeed_m_s", "altitude_m") if k in flight}
    known = {f.name for f in dataclasses.fields(SimConfig)}
    sitl = _table(raw, "sitl", source)
    unknown = sorted(set(sitl) - known)
    if unknown:
        raise ScenarioError(f"{source}: unknown [sitl] key(s) {unknown}; valid: "
                            + ", ".join(sorted(known)))
    values.update(sitl)
    gains = _table(raw, "gains", source)
    start = tuple((name, float(spec.get("start", 0.0))) for name, spec in gains.items())
    for name, value in start:
        if name in SAS_CONFIG_FIELDS:
            values[SAS_CONFIG_FIELDS[name]] = value
    try:
        config = SimConfig(**values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{source}: [sitl] {err}") from err
    amp_deg = float(_table(raw, "excitation", source).get("amplitude_deg", 1.0))
    metrics = _table(raw, "metrics", source)
    targets = tuple((name, float(spec["target"])) for name, spec in metrics.items()
                    if isinstance(spec, dict) and "target" in spec)
    return TruthSettings(source, (float(band[0]), float(band[1])), config,
                         math.radians(amp_deg), start, targets)
