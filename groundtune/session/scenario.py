"""The one scenario loader: a TOML file -> a frozen :class:`Scenario` -> configuration objects.

A scenario is everything one tuning session needs: the vehicle and its profile, the flight
condition and SITL settings, the gains (parameter names, start values, bounds, maximum step,
perturbation, how each enters the loop), the metrics with targets and thresholds, the
excitation, the identification band, the strategy and stop rule, the seeds and the safety
limits. The schema is :data:`SCHEMA` (:mod:`groundtune.session.scenario_schema`, documented
in ``scenarios/README.md``). Unknown keys, wrong types and out-of-range values raise
:class:`~groundtune.errors.ScenarioError` naming the key (``[gains.SAS_KQ] max_step``) and the
valid values. The ``[sitl]`` table is the
simulator's: kept here as numbers, its keys are checked where the simulator runs
(``groundtune.evaluation.sim_setup``, the SITL process), so that ``tune --connect`` to a real
aircraft does not need sitl_bridge.

Precedence: command-line argument > scenario file > the defaults in :data:`SCHEMA`; the CLI
applies its overrides with :func:`dataclasses.replace` or the ``*_config`` arguments.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from groundtune.core.placement import FeedbackTerm
from groundtune.core.safety import SafetyLimits
from groundtune.core.strategies.registry import strategy_config
from groundtune.core.tuner_config import TunerConfig
from groundtune.errors import ScenarioError
from groundtune.protocol.session import ExcitationPlan, SessionConfig
from groundtune.session.scenario_files import SCENARIO_DIR, resolve_scenario_path
from groundtune.session.scenario_schema import (
    GAIN_KEYS,
    LOES_STATES,
    METRIC_KEYS,
    SCHEMA,
    no_unknown,
    section,
)
from groundtune.toml_file import read_toml

if TYPE_CHECKING:
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions

__all__ = ["Scenario", "GainSpec", "MetricSpec", "SCHEMA", "LOES_STATES", "load_scenario",
           "scenario_from_dict", "SCENARIO_DIR", "builtin_scenario", "resolve_scenario_path",
           "DEFAULT_SCENARIO", "TUNE_SCENARIO"]

_DEG = math.pi / 180.0

#: ``[sitl]`` keys that are text (SimConfig's autopilot personality and its starting mode).
_SITL_TEXT_FIELDS = ("autopilot", "autopilot_mode")

@dataclass(frozen=True)
class GainSpec:
    """One tuned gain (vehicle parameter), SI."""

    name: str
    start: float | None
    lower: float
    upper: float
    max_step: float
    perturbation: float
    perturbation_floor: float
    perturbation_max: float | None
    feedback_state: str | None
    feedback_sign: float


@dataclass(frozen=True)
class MetricSpec:
    """One metric with its target and relative threshold."""

    name: str
    target: float
    threshold: float


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Sections are dicts of validated values (SI, defaults filled)."""

    name: str
    description: str
    source: str
    vehicle: Mapping[str, Any]
    flight: Mapping[str, Any]
    sitl: Mapping[str, Any]
    gains: tuple[GainSpec, ...]
    metrics: tuple[MetricSpec, ...]
    excitation: Mapping[str, Any]
    identification: Mapping[str, Any]
    strategy: Mapping[str, Any]
    stop_rule: str
    seeds: Mapping[str, int]
    safety: Mapping[str, Any]
    session: Mapping[str, Any]
    raw: Mapping[str, Any] = field(compare=False, repr=False)

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Parameter names of the tuned gains, in order."""
        return tuple(g.name for g in self.gains)

    @property
    def start_gains(self) -> tuple[float, ...] | None:
        """Start values, or None when any gain starts from the vehicle's value."""
        starts = tuple(g.start for g in self.gains)
        if any(s is None for s in starts):
            return None
        return tuple(float(s or 0.0) for s in starts)

    def tuner_config(self) -> TunerConfig:
        """The problem and the strategy as :class:`~groundtune.core.tuner_config.TunerConfig`."""
        g, st = self.gains, self.strategy
        feedback = None
        if all(x.feedback_state is not None for x in g):
            feedback = tuple(FeedbackTerm(LOES_STATES[x.feedback_state or ""], x.feedback_sign)
                             for x in g)
        return TunerConfig(
            gain_names=self.gain_names, metric_names=tuple(m.name for m in self.metrics),
            targets=tuple(m.target for m in self.metrics),
            thresholds=tuple(m.threshold for m in self.metrics),
            lower=tuple(x.lower for x in g), upper=tuple(x.upper for x in g),
            max_step=tuple(x.max_step for x in g),
            perturbation_floor=tuple(x.perturbation_floor for x in g),
            perturbation_max=tuple(x.max_step if x.perturbation_max is None
                                   else x.perturbation_max for x in g),
            first_update=st["first_update"], hold_tau=st["hold_tau"],
            max_maneuvers=st["max_maneuvers"], feedback=feedback,
            strategy=strategy_config(self.strategy_name, {
                **st, "perturbation_rel": g[0].perturbation,
                "metric_set": self.identification["metric_set"]}),
        )

    @property
    def strategy_name(self) -> str:
        """The registered strategy: ``[strategy] name``, ``paper`` with the statistical stop
        rule being ``statistical``."""
        name = str(self.strategy["name"])
        return "statistical" if name == "paper" and self.stop_rule == "statistical" else name

    def safety_limits(self) -> SafetyLimits:
        """The limits as :class:`~groundtune.core.safety.SafetyLimits`."""
        s, g = self.safety, self.gains
        return SafetyLimits(
            gain_names=self.gain_names, lower=tuple(x.lower for x in g),
            upper=tuple(x.upper for x in g), max_step=tuple(x.max_step for x in g),
            min_zeta=s["min_zeta"], max_pole_real_rad_s=s["max_pole_real_rad_s"],
            max_rel_sigma=s["max_rel_sigma"], min_input_rms_rad=s["min_input_rms_deg"] * _DEG,
            tau_range_s=(s["tau_min_s"], s["tau_max_s"]), actuator_tau_s=self.actuator_tau_s,
            identified_band_rad_s=tuple(2.0 * math.pi * float(f)  # type: ignore[arg-type]
                                        for f in self.identification["band_hz"]),
            **{k: s[k] for k in ("min_gain_margin_db", "min_phase_margin_deg")})

    @property
    def actuator_tau_s(self) -> float:
        """The elevator's first-order lag [s]: ``[safety] actuator_tau_s``, else the vehicle
        profile's ``actuator_tau_s`` (0 when the profile does not state it or cannot be read:
        a live session refuses an unreadable profile itself, naming it)."""
        if self.safety["actuator_tau_s"] is not None:
            return float(self.safety["actuator_tau_s"])
        from groundtune.link.profiles import load_profile

        try:
            return load_profile(str(self.vehicle["profile"])).actuator_tau_s
        except ScenarioError:
            return 0.0

    def excitation_plan(self) -> ExcitationPlan:
        """What the session asks to fly."""
        e = self.excitation
        return ExcitationPlan(e["shape"], e["amplitude_deg"] * _DEG, e["duration_s"],
                              e["f_min_hz"], e["f_max_hz"], e["lead_s"], e["tail_s"],
                              e["sign_pair_gap_s"], e["sign_pair_from"], e["preroll_s"],
                              e["preroll_lead_s"], e["preroll_tail_s"])

    def excitation_spec(self) -> ExcitationSpec:
        """The excitation as ``groundtune.core.excitation.ExcitationSpec``."""
        from groundtune.core.excitation import ExcitationSpec

        p = self.excitation_plan()
        return ExcitationSpec(p.shape, p.amplitude_rad, p.duration_s, p.f_min_hz,  # type: ignore[arg-type]
                              p.f_max_hz, p.sign_pair_gap_s, preroll_s=p.spec_preroll_s)

    def identify_options(self, tau_s: float | None = None,
                         flown: ExcitationPlan | None = None) -> IdentifyOptions:
        """The identification settings (``tau_s``: hold this delay; ``flown``: the plan the
        maneuver flew, ``Identify.excitation``, which says whether it is a sign pair or a
        pre-rolled period; None: as ``[excitation]`` states, a sign pair when
        ``sign_pair_gap_s > 0``)."""
        from groundtune.core.identify import IdentifyOptions

        i, e = self.identification, self.excitation
        plan = self.excitation_plan() if flown is None else flown
        pair = ((e["lead_s"], e["duration_s"], e["sign_pair_gap_s"])
                if e["sign_pair_gap_s"] > 0.0 else None) if flown is None else flown.sign_pair_s
        return IdentifyOptions(band_hz=(float(i["band_hz"][0]), float(i["band_hz"][1])),
                               sign_pair_s=pair, df_hz=i["df_hz"], tau_s=tau_s,
                               metric_set=i["metric_set"],
                               coloured=i["coloured"], covariance=i["covariance"],
                               method=i["method"],
                               channels=tuple(c.strip() for c in i["channels"].split(",")),
                               period_s=plan.period_s, excited_hz=plan.period_lines_hz)

    def session_config(self, *, keep: bool = False, mode: str = "live",
                       start_gains: tuple[float, ...] | None = None) -> SessionConfig:
        """The whole session configuration (CLI overrides as arguments)."""
        s = self.session
        return SessionConfig(
            tuner=self.tuner_config(), safety=self.safety_limits(),
            excitation=self.excitation_plan(), source=self.excitation["source"],
            start_gains=start_gains if start_gains is not None else self.start_gains,
            settle_s=s["settle_s"], write_timeout_s=s["write_timeout_s"],
            identify_timeout_s=s["identify_timeout_s"], revert_timeout_s=s["revert_timeout_s"],
            window_margin_s=s["window_margin_s"], pilot_timeout_s=s["pilot_timeout_s"],
            max_rejects=s["max_rejects"], keep=keep, mode=mode,  # type: ignore[arg-type]
        )


# --- loading --------------------------------------------------------------------------------


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (or a shipped one by name: resolve_scenario_path).

    Raises
    ------
    ScenarioError
        If the file cannot be read or parsed, or any key is unknown, mistyped or out of range.
    """
    p = resolve_scenario_path(path)
    raw = read_toml(p)
    return scenario_from_dict(raw, source=p.name)


DEFAULT_SCENARIO = "paper_model_based"
"""The scenario whose identification settings ``identify`` and ``replay`` use when neither
``--scenario`` nor a journal says otherwise (one maneuver per record: a file of unknown origin
is not assumed to hold a sign-paired maneuver)."""

TUNE_SCENARIO = "paper_fr_pair"
"""The scenario ``groundtune tune`` flies without arguments: the product's best configuration
on the paper's case (the model-based strategy on the frequency-response identifier, each
maneuver flown as a sign pair; 97/100 by the estimator-free truth). Grauer's exact procedure is
``paper_baseline``."""


def builtin_scenario(name: str = DEFAULT_SCENARIO) -> Scenario:
    """A scenario shipped in ``scenarios/`` by name (without ``.toml``)."""
    path = SCENARIO_DIR / f"{name}.toml"
    if not path.is_file():
        known = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
        raise ScenarioError(f"no built-in scenario {name!r}; valid: {', '.join(known)}")
    return load_scenario(path)


def scenario_from_dict(raw: Mapping[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed TOML document (also used to rebuild a scenario from a journal)."""
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"{source}: a scenario is a table, got {type(raw).__name__}")
    known = set(SCHEMA) | {"gains", "metrics", "sitl"}
    no_unknown(raw, known, source, "top level")
    sec = {name: section(raw.get(name, {}), keys, f"{source}: [{name}]")
           for name, keys in SCHEMA.items()}
    gains = _gains(raw.get("gains"), source)
    metrics = _metrics(raw.get("metrics"), sec["identification"]["metric_set"], source)
    sitl = _sitl(raw.get("sitl", {}), source)
    _cross_checks(sec, source)
    scenario = Scenario(
        name=sec["scenario"]["name"], description=sec["scenario"]["description"], source=source,
        vehicle=sec["vehicle"], flight=sec["flight"], sitl=sitl, gains=gains, metrics=metrics,
        excitation=sec["excitation"], identification=sec["identification"],
        strategy=sec["strategy"], stop_rule=sec["stop"]["rule"], seeds=sec["seeds"],
        safety=sec["safety"], session=sec["session"], raw=dict(raw),
    )
    try:  # the consumers' own validation, at load time
        scenario.excitation_spec()
        scenario.identify_options()
        scenario.session_config()
    except ScenarioError as err:
        raise ScenarioError(f"{source}: {err}") from err
    return scenario


def _gains(table: Any, source: str) -> tuple[GainSpec, ...]:
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError(f"{source}: [gains] needs at least one [gains.<PARAMETER>] table")
    out = []
    for name, entry in table.items():
        where = f"{source}: [gains.{name}]"
        v = section(entry, GAIN_KEYS, where)
        if v["min"] >= v["max"]:
            raise ScenarioError(f"{where} min = {v['min']!r} must be < max = {v['max']!r}")
        if v["start"] is not None and not v["min"] <= v["start"] <= v["max"]:
            raise ScenarioError(f"{where} start = {v['start']!r} outside [min, max] = "
                                f"[{v['min']!r}, {v['max']!r}]")
        if v["feedback_sign"] not in (-1.0, 1.0):
            raise ScenarioError(f"{where} feedback_sign = {v['feedback_sign']!r}; valid: -1, 1")
        out.append(GainSpec(str(name), v["start"], v["min"], v["max"], v["max_step"],
                            v["perturbation"], v["perturbation_floor"], v["perturbation_max"],
                            v["feedback_state"], v["feedback_sign"]))
    if len({g.perturbation for g in out}) > 1:
        raise ScenarioError(f"{source}: [gains.*] perturbation must be the same for every gain")
    return tuple(out)


def _metrics(table: Any, metric_set: str, source: str) -> tuple[MetricSpec, ...]:
    from groundtune.core.metrics import METRIC_SETS

    if metric_set not in METRIC_SETS:
        raise ScenarioError(f"{source}: [identification] metric_set = {metric_set!r}; valid: "
                            + ", ".join(METRIC_SETS))
    valid = METRIC_SETS[metric_set][0]
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError(f"{source}: [metrics] needs a table per metric; valid names for "
                            f"metric set {metric_set!r}: {', '.join(valid)}")
    no_unknown(table, set(valid), source, f"[metrics] (metric set {metric_set!r})")
    out = []
    for name, entry in table.items():
        v = section(entry, METRIC_KEYS, f"{source}: [metrics.{name}]")
        out.append(MetricSpec(str(name), v["target"], v["threshold"]))
    return tuple(out)


def _sitl(table: Any, source: str) -> dict[str, float | str]:
    """The ``[sitl]`` table as numbers; its keys are checked by the simulator (module doc)."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: [sitl] must be a table")
    out: dict[str, float | str] = {}
    for name, value in table.items():
        if name in _SITL_TEXT_FIELDS:  # the autopilot personality and its starting mode
            if not isinstance(value, str):
                raise ScenarioError(f"{source}: [sitl] {name} = {value!r}: expected a string")
            out[name] = value
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{source}: [sitl] {name} = {value!r}: expected a number")
        out[str(name)] = float(value)
    return out


def _cross_checks(sec: Mapping[str, Mapping[str, Any]], source: str) -> None:
    e, i, s = sec["excitation"], sec["identification"], sec["safety"]
    if e["f_min_hz"] >= e["f_max_hz"]:
        raise ScenarioError(f"{source}: [excitation] f_min_hz = {e['f_min_hz']!r} must be < "
                            f"f_max_hz = {e['f_max_hz']!r}")
    if e["sign_pair_gap_s"] > 0.0 and e["source"] == "pilot":
        raise ScenarioError(f"{source}: [excitation] sign_pair_gap_s needs source = onboard or "
                            "gcs (a pilot's maneuver has no known halves to cut)")
    quiet = e["lead_s"] if e["preroll_lead_s"] is None else e["preroll_lead_s"]
    if e["preroll_s"] > 0.0 and (e["shape"] != "multisine" or e["source"] == "pilot"
                                 or quiet < 0.2 or e["preroll_s"] > e["duration_s"]):
        raise ScenarioError(f"{source}: [excitation] preroll_s > 0 needs shape = multisine, "
                            "source = onboard or gcs, lead_s (or preroll_lead_s) >= 0.2 (the "
                            "trim is read in the lead) and preroll_s <= duration_s")
    if e["preroll_s"] == 0.0 and (e["preroll_lead_s"] is not None
                                  or e["preroll_tail_s"] is not None):
        raise ScenarioError(f"{source}: [excitation] preroll_lead_s and preroll_tail_s are the "
                            "lead and tail of a pre-rolled maneuver: they need preroll_s > 0")
    if e["sign_pair_from"] > 1 and e["source"] != "onboard":
        raise ScenarioError(f"{source}: [excitation] sign_pair_from > 1 needs source = onboard "
                            "(the ground-streamed stick plays the scenario's one signal)")
    if i["band_hz"][0] <= 0.0:
        raise ScenarioError(f"{source}: [identification] band_hz = {i['band_hz']!r}: the lower "
                            "edge must be > 0")
    if s["tau_min_s"] >= s["tau_max_s"]:
        raise ScenarioError(f"{source}: [safety] tau_min_s must be < tau_max_s")
