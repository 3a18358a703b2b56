"""Strategy variants: a scenario with some of its keys overridden, by a small mini-language.

A spec is ``+``-joined parts, each a name of :data:`STRATEGY_VARIANTS` (``"statistical"``,
``"broyden"``, ...), a dotted ``path=value`` into the scenario's tables
(``"strategy.max_maneuvers=20"``, ``"gains.SAS_KQ.perturbation_max=0.02"``), or an
``identify.FIELD=VALUE`` override of :class:`groundtune.core.identify.IdentifyOptions`. An
``identify.`` field that is a key of the scenario's ``[identification]`` table is written there
(so the tuner, the identifier and the truth all see it); the other fields are kept in
:attr:`Variant.identify_overrides` and applied by :meth:`Variant.identify_options`, which both
the in-process driver and the truth use.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from groundtune.errors import ScenarioError
from groundtune.session.scenario import SCHEMA, Scenario, scenario_from_dict

if TYPE_CHECKING:
    from groundtune.core.identify import IdentifyOptions
    from groundtune.protocol.session_commands import ExcitationPlan

__all__ = ["STRATEGY_VARIANTS", "Variant", "variant", "apply_strategy",
           "split_identify_overrides"]

#: Named strategy variants: overrides of ``(section, key) -> value`` of the scenario.
STRATEGY_VARIANTS: dict[str, dict[tuple[str, ...], Any]] = {
    "paper": {},
    "threshold": {("stop", "rule"): "threshold"},
    "statistical": {("stop", "rule"): "statistical"},
    "perturb": {("strategy", "sensitivity_update"): "perturb"},
    "broyden": {("strategy", "sensitivity_update"): "broyden"},
    "reuse": {("strategy", "sensitivity_update"): "reuse"},
    "central": {("strategy", "differences"): "central"},
    "backward": {("strategy", "differences"): "backward"},
    "noplacement": {("strategy", "first_update"): "none"},
}



@dataclass(frozen=True)
class Variant:
    """A scenario with a strategy variant applied.

    Attributes
    ----------
    scenario : the scenario, its tables overridden by the spec.
    spec : the variant spec (``"paper"``: the scenario as is).
    identify_overrides : IdentifyOptions fields that are not scenario keys.
    """

    scenario: Scenario
    spec: str = "paper"
    identify_overrides: Mapping[str, Any] = field(default_factory=dict)

    def identify_options(self, tau_s: float | None = None,
                         flown: ExcitationPlan | None = None) -> IdentifyOptions:
        """The identification settings of the variant (``tau_s``: hold this delay; ``flown``:
        the plan the maneuver flew, as :meth:`Scenario.identify_options`)."""
        return replace(self.scenario.identify_options(tau_s, flown), **self.identify_overrides)

    @property
    def key(self) -> str:
        """What the truth and the target gains depend on (cache key): every scenario table,
        [strategy] and [stop] included, and the identification overrides."""
        tables = sorted((k, repr(v)) for k, v in self.scenario.raw.items())
        return repr((tables, sorted((k, repr(v)) for k, v in self.identify_overrides.items())))


def variant(scenario: Scenario, spec: str = "paper") -> Variant:
    """``scenario`` with the variant ``spec`` applied (see the module doc).

    Raises
    ------
    ScenarioError
        For an unknown variant name or an invalid override (named by the scenario loader).
    """
    if spec == "paper":
        return Variant(scenario)
    rest, options = split_identify_overrides(spec)
    overrides = [_overrides(p.strip()) for p in rest.split("+") if p.strip()]
    in_table = {k: v for k, v in options.items() if k in SCHEMA["identification"]}
    overrides += [{("identification", k): v} for k, v in in_table.items()]
    raw = copy.deepcopy(dict(scenario.raw))
    for paths in overrides:
        for path, value in paths.items():
            table = raw
            for name in path[:-1]:
                table = table.setdefault(name, {})
                if not isinstance(table, dict):
                    raise ScenarioError(f"strategy {spec!r}: {name!r} is not a table")
            table[path[-1]] = value
    sc = scenario_from_dict(raw, source=f"{scenario.source} [{spec}]")
    return Variant(sc, spec, {k: v for k, v in options.items() if k not in in_table})


def apply_strategy(scenario: Scenario, spec: str) -> Scenario:
    """The scenario with a strategy variant applied (:func:`variant`'s scenario).

    Raises
    ------
    ScenarioError
        For an unknown variant name or an invalid override (named by the scenario loader).
    """
    return variant(scenario, spec).scenario


def split_identify_overrides(spec: str) -> tuple[str, dict[str, Any]]:
    """Separate ``identify.<field>=value`` parts (driver-level overrides of
    :class:`groundtune.core.identify.IdentifyOptions`, e.g. ``identify.covariance=sensor``)
    from the scenario parts of a strategy spec.

    Raises
    ------
    ScenarioError
        For a field that :class:`IdentifyOptions` does not have, or an invalid value.
    """
    from groundtune.core.identify import IdentifyOptions

    valid = {f.name for f in fields(IdentifyOptions)} - {"tau_s"}
    rest: list[str] = []
    options: dict[str, Any] = {}
    for part in (p.strip() for p in spec.split("+") if p.strip()):
        if not part.startswith("identify."):
            rest.append(part)
            continue
        name, _, text = part[len("identify."):].partition("=")
        if name not in valid or not text:
            raise ScenarioError(f"identification override {part!r}; valid fields: "
                                f"{', '.join(sorted(valid))} (as identify.FIELD=VALUE)")
        options[name] = _parse_value(text)
    try:
        IdentifyOptions(**options)
    except (ScenarioError, TypeError) as err:
        raise ScenarioError(f"identification overrides {options}: {err}") from err
    return "+".join(rest), options


def _overrides(part: str) -> dict[tuple[str, ...], Any]:
    if part in STRATEGY_VARIANTS:
        return STRATEGY_VARIANTS[part]
    if "=" in part and "." in part.split("=", 1)[0]:
        path, text = part.split("=", 1)
        keys = tuple(k.strip() for k in path.split("."))
        if all(keys):
            return {keys: _parse_value(text.strip())}
    raise ScenarioError(f"unknown strategy variant {part!r}; valid: "
                        f"{', '.join(STRATEGY_VARIANTS)} or a dotted path=value")


def _parse_value(text: str) -> Any:
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
