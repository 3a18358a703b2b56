"""One source of identification settings for ``identify`` and ``replay`` (issue 14, item 4).

The settings come from one place, in this order:

1. ``--scenario FILE|NAME`` when given;
2. else the session journal beside the data file (``journal.jsonl``, or ``--journal PATH``):
   the scenario the session flew, from its header;
3. else the default scenario (:data:`groundtune.session.scenario.DEFAULT_SCENARIO`), the one
   ``groundtune tune`` flies without arguments.

Command-line flags (``--method``, ``--band``, ``--tau``, ``--coloured`` ...) override single
keys of that scenario and are reported as overrides. :func:`describe` is the line both commands
print (first line of the text report; ``settings`` in the JSON): method, channels, band, delay
handling, covariance and where they came from.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from groundtune.core.identify import METHODS, IdentifyOptions
from groundtune.core.metrics import METRIC_SETS
from groundtune.errors import DataError, ScenarioError
from groundtune.session.scenario import (
    DEFAULT_SCENARIO,
    Scenario,
    builtin_scenario,
    load_scenario,
    scenario_from_dict,
)

__all__ = ["IdentificationSettings", "add_settings_arguments", "resolve_settings", "describe",
           "scenario_of", "settings_dict"]


@dataclass(frozen=True)
class IdentificationSettings:
    """What ``identify``/``replay`` identify with.

    Attributes
    ----------
    scenario : the scenario the settings come from.
    options : its identification options, command-line overrides applied (``tau_s`` set only
        when ``--tau`` was given).
    hold_tau : the session holds maneuver 1's delay for the later maneuvers (the scenario's
        ``[strategy] hold_tau``), unless ``--tau`` holds a value for all.
    source : where the settings came from (scenario file, journal, default scenario).
    overrides : the command-line overrides applied, as ``key=value`` texts.
    journal : the journal read, if any.
    """

    scenario: Scenario
    options: IdentifyOptions
    hold_tau: bool
    source: str
    overrides: tuple[str, ...]
    journal: Path | None = None

    @property
    def v0_m_s(self) -> float | None:
        """The scenario's trim airspeed [m/s] (what the live session identifies with)."""
        value = float(self.scenario.flight.get("airspeed_m_s", 0.0))
        return value if value > 0.0 else None


def add_settings_arguments(parser: argparse.ArgumentParser, *, journal: bool = True) -> None:
    """``--scenario``, ``--journal`` and the per-key overrides (all default to the scenario)."""
    parser.add_argument("--scenario", default=None, metavar="FILE|NAME",
                        help="identification settings from this scenario (default: the "
                        "journal beside the file, else the default scenario "
                        f"{DEFAULT_SCENARIO})")
    if journal:
        parser.add_argument("--journal", type=Path, default=None, metavar="JOURNAL.jsonl",
                            help="session journal (default: journal.jsonl beside the file)")
    parser.add_argument("--method", default=None, choices=METHODS,
                        help="override the scenario's [identification] method")
    parser.add_argument("--band", type=float, nargs=2, default=None, metavar=("FMIN", "FMAX"),
                        help="override the scenario's identification band [Hz]")
    parser.add_argument("--tau", type=float, default=None, metavar="S",
                        help="hold the delay at this value [s] (equation error) or start the "
                        "LOES delay search there (frequency response)")
    parser.add_argument("--coloured", action=argparse.BooleanOptionalAction, default=None,
                        help="override the scenario's coloured-residual covariance")
    parser.add_argument("--covariance", default=None, choices=("residual", "sensor"),
                        help="override the scenario's covariance")
    parser.add_argument("--metrics", default=None, choices=sorted(METRIC_SETS),
                        help="override the scenario's metric set")
    parser.add_argument("--channels", default=None, metavar="q,az[,alpha]",
                        help="override the frequency-response outputs")


def scenario_of(journal: Path) -> Scenario:
    """The scenario a session journal was flown with (from its header)."""
    from groundtune.session.journal import _plain_tree, read_journal

    read = read_journal(journal)
    try:
        raw, source = read.header["scenario"]["raw"], read.header["scenario"]["source"]
    except (KeyError, TypeError) as err:
        raise DataError(f"{journal}: the journal header has no scenario ({err})") from err
    table = _plain_tree(raw)
    ident = table.setdefault("identification", {})
    if isinstance(ident, dict) and "method" not in ident:
        ident["method"] = _flown_method(read.notes)
    return scenario_from_dict(table, source=f"journal {journal} ({source})")


def _flown_method(notes: tuple[dict[str, Any], ...]) -> str:
    """The method a session identified with when its scenario does not say: the journal's
    identification notes name it; a journal whose notes do not was written before the
    ``method`` key existed, when equation error was the only method."""
    for note in notes:
        data = note.get("data", {})
        if note.get("what") == "identification" and isinstance(data, dict) and "method" in data:
            return str(data["method"])
    return "equation_error"


def _scenario(name: str) -> Scenario:
    if name.endswith(".toml") or Path(name).is_file():
        return load_scenario(name)
    return builtin_scenario(name)


def resolve_settings(args: argparse.Namespace, data_file: str | Path) -> IdentificationSettings:
    """The settings for ``data_file`` (see the module docstring for the order)."""
    journal = getattr(args, "journal", None)
    if journal is None:
        beside = Path(data_file).parent / "journal.jsonl"
        journal = beside if beside.is_file() else None
    elif not Path(journal).is_file():
        raise DataError(f"journal {str(journal)!r} does not exist")
    if args.scenario is not None:
        scenario, source, journal = _scenario(args.scenario), f"scenario {args.scenario}", None
    elif journal is not None:
        scenario = scenario_of(Path(journal))
        source = f"journal {journal} (scenario {scenario.name})"
    else:
        scenario = builtin_scenario(DEFAULT_SCENARIO)
        source = f"default scenario {DEFAULT_SCENARIO}"
    options, overrides = _apply_overrides(scenario.identify_options(), args)
    hold = bool(scenario.strategy["hold_tau"]) and options.tau_s is None
    return IdentificationSettings(scenario, options, hold, source, overrides,
                                  None if journal is None else Path(journal))


def _apply_overrides(options: IdentifyOptions, args: argparse.Namespace
                     ) -> tuple[IdentifyOptions, tuple[str, ...]]:
    changes: dict[str, Any] = {}
    if getattr(args, "band", None) is not None:
        changes["band_hz"] = (float(args.band[0]), float(args.band[1]))
    if getattr(args, "channels", None) is not None:
        changes["channels"] = tuple(c.strip() for c in args.channels.split(","))
    for key, field in (("method", "method"), ("tau", "tau_s"), ("coloured", "coloured"),
                       ("covariance", "covariance"), ("metrics", "metric_set"),
                       ("df", "df_hz"), ("alpha_equation", "alpha_equation"),
                       ("eiv", "eiv_correction")):
        value = getattr(args, key, None)
        if value is not None:
            changes[field] = value
    try:
        return replace(options, **changes), tuple(f"{k}={v}" for k, v in changes.items())
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"identification overrides {changes}: {err}") from err


def describe(settings: IdentificationSettings, delay: str | None = None) -> str:
    """One line: method, channels, band, delay handling, covariance, source."""
    o = settings.options
    if delay is None:
        delay = delay_handling(settings)
    what = (f"q,a_z{',alpha' if 'alpha' in o.channels else ''} frequency responses"
            if o.method == "frequency_response" else "alpha,q,a_z equation error")
    extra = f"; overrides {', '.join(settings.overrides)}" if settings.overrides else ""
    cov = (f"covariance {o.covariance}, coloured {'on' if o.coloured else 'off'}"
           if o.method == "equation_error" else "covariance from the sensor noise")
    return (f"identification: method {o.method} ({what}), band {o.band_hz[0]:g}-"
            f"{o.band_hz[1]:g} Hz, delay {delay}, {cov}, metrics {o.metric_set} "
            f"[from {settings.source}{extra}]")


def delay_handling(settings: IdentificationSettings) -> str:
    """How the delay is treated, in words."""
    o = settings.options
    if o.method == "frequency_response":
        start = (f"search started at {o.tau_s:g} s" if o.tau_s is not None else
                 "search started at the stick-to-elevator delay"
                 + (", after maneuver 1 at maneuver 1's delay" if settings.hold_tau else ""))
        return f"fitted with the LOES ({start})"
    if o.tau_s is not None:
        return f"held at {o.tau_s:g} s"
    if settings.hold_tau:
        return "estimated on maneuver 1, then held (as the session does)"
    return "estimated"


def settings_dict(settings: IdentificationSettings, text: str) -> dict[str, Any]:
    """The settings as JSON-ready data (``text``: the :func:`describe` line)."""
    o = settings.options
    return {"source": settings.source, "method": o.method, "band_hz": list(o.band_hz),
            "channels": list(o.channels), "tau_s": o.tau_s, "hold_tau": settings.hold_tau,
            "overrides": list(settings.overrides),
            "journal": None if settings.journal is None else str(settings.journal),
            "text": text}
