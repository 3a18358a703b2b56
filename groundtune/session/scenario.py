"""The one scenario loader: a TOML file -> a frozen :class:`Scenario` -> configuration objects.

A scenario is everything one tuning session needs: the vehicle and its profile, the flight
condition and SITL settings, the gains (parameter names, start values, bounds, maximum step,
perturbation, how each enters the loop), the metrics with targets and thresholds, the
excitation, the identification band, the strategy and stop rule, the seeds and the safety
limits. The schema is :data:`SCHEMA` (documented in ``scenarios/README.md``). Unknown keys,
wrong types and out-of-range values raise :class:`~groundtune.errors.ScenarioError` naming the
key (``[gains.SAS_KQ] max_step``) and the valid values. The ``[sitl]`` table is the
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
from groundtune.core.strategies.registry import STRATEGIES, strategy_config
from groundtune.core.tuner_config import TunerConfig
from groundtune.errors import ScenarioError
from groundtune.protocol.session import ExcitationPlan, SessionConfig
from groundtune.session.scenario_files import SCENARIO_DIR, resolve_scenario_path
from groundtune.toml_file import read_toml

if TYPE_CHECKING:
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions

__all__ = ["Scenario", "GainSpec", "MetricSpec", "SCHEMA", "LOES_STATES", "load_scenario",
           "scenario_from_dict", "SCENARIO_DIR", "builtin_scenario", "resolve_scenario_path",
           "DEFAULT_SCENARIO", "TUNE_SCENARIO"]

_DEG = math.pi / 180.0

#: State order of the short-period LOES (``core.loes``): what ``feedback_state`` may name.
LOES_STATES: dict[str, int] = {"alpha": 0, "q": 1}

#: ``[sitl]`` keys that are text (SimConfig's autopilot personality and its starting mode).
_SITL_TEXT_FIELDS = ("autopilot", "autopilot_mode")

_REQUIRED = object()


@dataclass(frozen=True)
class _Key:
    """One key of the schema: type, default, range (open/closed), choices."""

    kind: type | tuple[type, ...]
    default: Any = _REQUIRED
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    choices: tuple[Any, ...] | None = None
    length: int | None = None
    doc: str = ""


def _f(default: Any = _REQUIRED, lo: float | None = None, hi: float | None = None,
       open_lo: bool = False, doc: str = "") -> _Key:
    return _Key(float, default, lo, hi, open_lo, doc=doc)


def _c(default: Any, *choices: str, doc: str = "") -> _Key:
    return _Key(str, default, choices=choices, doc=doc)


#: The schema: section -> key -> rule. ``gains.<PARAM>`` and ``metrics.<name>`` are tables of
#: :data:`GAIN_KEYS` and :data:`METRIC_KEYS`. ``[sitl]`` is kept as data (numbers): its keys
#: are the simulator's and are checked where the simulator runs
#: (``sitl_bridge.scenario_sim.sim_config_from_tables``), so that the live path never imports
#: sitl_bridge.
SCHEMA: dict[str, dict[str, _Key]] = {
    "scenario": {"name": _Key(str), "description": _Key(str, "")},
    "vehicle": {"profile": _Key(str, "sitl"), "airframe": _Key(str, "ultrastick120"),
                # real autopilots (groundtune.session.autopilot_link)
                "mode": _Key(str, "", doc="flight mode set for the session ('' = leave it)"),
                "arming": _c("leave", "leave", "require_armed", "arm",
                             doc="leave it alone | refuse a disarmed vehicle | may arm it")},
    "flight": {"airspeed_m_s": _f(24.384, 1.0, 150.0), "altitude_m": _f(304.8, -400.0, 20000.0),
               # the condition checked before and over each maneuver (autopilot profiles)
               "airspeed_tol_m_s": _f(2.0, 0.0, 50.0, open_lo=True),
               "altitude_tol_m": _f(30.0, 0.0, 5000.0, open_lo=True),
               "max_roll_deg": _f(10.0, 0.0, 90.0, open_lo=True),
               "condition_wait_s": _f(20.0, 0.0, 600.0)},
    "excitation": {
        "source": _c("onboard", "onboard", "gcs", "pilot"),
        "shape": _c("multisine", "multisine", "sweep", "3211", "doublet"),
        "amplitude_deg": _f(2.0, 0.0, 25.0, open_lo=True),
        "duration_s": _f(10.0, 0.5, 120.0),
        "f_min_hz": _f(0.1, 0.0, 25.0, open_lo=True), "f_max_hz": _f(2.0, 0.0, 25.0, open_lo=True),
        "lead_s": _f(1.5, 0.0, 30.0), "tail_s": _f(1.5, 0.0, 30.0),
        "sign_pair_gap_s": _f(0.0, 0.0, 30.0, doc="0: off; > 0: u, this gap [s], -u as one "
                              "maneuver, identified as two windows pooled (frequency_response)"),
        "sign_pair_from": _Key(int, 1, 1, 200, doc="with sign_pair_gap_s > 0: the first "
                               "maneuver (1-based) flown as a sign pair; those before it play "
                               "u once"),
    },
    "identification": {
        "band_hz": _Key(list, [0.1, 2.0], length=2),
        "df_hz": _f(None, 0.0, 10.0, open_lo=True),
        "metric_set": _Key(str, "zeta_wn"),
        "coloured": _Key(bool, False),
        "covariance": _c("residual", "residual", "sensor", "residual_local"),
        # equation_error stays the default until the frequency-response method meets the
        # invariance target of issue #14 (bench/invariance.py); scenarios opt in by key
        "method": _c("equation_error", "equation_error", "frequency_response",
                     doc="equation_error (the paper's) or frequency_response (input-referenced "
                         "responses, equivalent-system match, no vane needed)"),
        "channels": _Key(str, "q,az",
                         doc="outputs of the frequency-response match: q with az and/or alpha"),
    },
    "strategy": {
        "name": _c("paper", *STRATEGIES,
                   doc="a strategy of groundtune.core.strategies.registry; paper with "
                       "[stop] rule = statistical is the statistical strategy"),
        "differences": _c("backward", "backward", "central"),
        "sensitivity_update": _c("perturb", "perturb", "broyden", "reuse"),
        "first_update": _c("pole_placement", "pole_placement", "none"),
        "hold_tau": _Key(bool, True),
        "floor_sigma": _f(4.0, 0.0, 100.0),
        "max_maneuvers": _Key(int, 12, 1, 200),
        "band_sigma": _f(2.0, 0.0, 10.0, open_lo=True,
                         doc="stop band half-width [sigma] (statistical, model_based)"),
        # model_based only (groundtune.core.strategies.model_based)
        "probe_scale": _f(0.5, 0.0, 10.0, open_lo=True,
                          doc="simultaneous perturbation length, max_step units"),
        "lm_damping": _f(1e-2, 0.0, 1e6, open_lo=True, doc="initial Levenberg-Marquardt damping"),
        "scale_prior_dof": _f(2.0, 0.0, 1e9,
                              doc="weight of the reported covariances' scale in the joint fit"),
        "locality": _f(0.7, 0.0, 1e9, open_lo=True,
                       doc="affine model's range, in max_step units (joint fit weighting)"),
        "trust_radius": _f(0.7, 0.0, 100.0, open_lo=True,
                           doc="largest Levenberg-Marquardt step, in max_step units"),
        "min_support": _f(1.0, 0.0, 100.0, open_lo=True,
                          doc="maneuvers' worth of data at the flown gains the stop needs"),
        "placement_delay": _c("none", "none", "approach", "all",
                              doc="pole placements with the identified delay in the loop"),
        "joint_weights": _c("own", "own", "pooled",
                            doc="joint fit weights: each maneuver's own covariance or the "
                                "locality-weighted mean of all (groundtune.core.joint_weights)"),
        "joint_scale": _c("theta", "theta", "metrics",
                          doc="joint fit variance factor: one over theta or one per metric"),
        "joint_serial": _c("none", "none", "hac",
                           doc="metric bands under serially correlated maneuver errors: none or "
                               "the Newey-West long-run variance (groundtune.core.joint_serial)"),
        "joint_serial_lags": _Key(int, 4, 1, 50,
                                  doc="lags of joint_serial = hac's Bartlett kernel"),
        "structural_width": _f(0.0, 0.0, 10.0,
                               doc="0: off; > 0: the structural mode (model_based), the "
                                   "relative error of the loop structure's predicted change"),
        "structural_min_support": _f(1.5, 1.0, 100.0,
                                     doc="maneuvers' worth of data the structural stop needs"),
    },
    "stop": {"rule": _c("threshold", "threshold", "statistical")},
    "seeds": {"sim": _Key(int, 0, 0, 2**63 - 1), "excitation": _Key(int, 0, 0, 2**63 - 1)},
    "safety": {
        "min_zeta": _f(0.15, 0.0, 2.0), "max_pole_real_rad_s": _f(-0.1, -100.0, 0.0),
        "max_rel_sigma": _f(0.5, 0.0, 10.0, open_lo=True), "min_input_rms_deg": _f(0.0, 0.0, 25.0),
        "tau_min_s": _f(0.0, 0.0, 1.0), "tau_max_s": _f(0.5, 0.0, 2.0, open_lo=True),
        "min_gain_margin_db": _f(6.0, 0.0, 40.0), "min_phase_margin_deg": _f(45.0, 0.0, 90.0),
        "actuator_tau_s": _f(None, 0.0, 1.0, doc="elevator first-order lag [s] in the margin "
                             "check; omitted: the vehicle profile's actuator_tau_s"),
    },
    "session": {
        "settle_s": _f(1.0, 0.0, 60.0), "write_timeout_s": _f(20.0, 0.1, 600.0),
        "identify_timeout_s": _f(60.0, 0.1, 3600.0), "revert_timeout_s": _f(20.0, 0.1, 600.0),
        "window_margin_s": _f(10.0, 0.0, 600.0), "pilot_timeout_s": _f(120.0, 1.0, 3600.0),
        "max_rejects": _Key(int, 2, 0, 20),
    },
}

GAIN_KEYS: dict[str, _Key] = {
    "start": _f(None, doc="value of maneuver 1; omitted: the vehicle's current value"),
    "min": _f(), "max": _f(),
    "max_step": _f(_REQUIRED, 0.0, None, open_lo=True),
    "perturbation": _f(0.10, 0.0, 1.0, open_lo=True),
    "perturbation_floor": _f(0.0, 0.0, None),
    "perturbation_max": _f(None, 0.0, None, open_lo=True,
                           doc="largest absolute perturbation; omitted: max_step"),
    "feedback_state": _Key(str, None, choices=tuple(LOES_STATES)),
    "feedback_sign": _f(-1.0, -1.0, 1.0),
}

METRIC_KEYS: dict[str, _Key] = {
    "target": _f(),
    "threshold": _f(0.02, 0.0, 1.0, open_lo=True),
}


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
                              e["sign_pair_gap_s"], e["sign_pair_from"])

    def excitation_spec(self) -> ExcitationSpec:
        """The excitation as ``groundtune.core.excitation.ExcitationSpec``."""
        from groundtune.core.excitation import ExcitationSpec

        p = self.excitation_plan()
        return ExcitationSpec(p.shape, p.amplitude_rad, p.duration_s, p.f_min_hz,  # type: ignore[arg-type]
                              p.f_max_hz, p.sign_pair_gap_s)

    def identify_options(self, tau_s: float | None = None,
                         flown: ExcitationPlan | None = None) -> IdentifyOptions:
        """The identification settings (``tau_s``: hold this delay; ``flown``: the plan the
        maneuver flew, ``Identify.excitation``, which says whether it is a sign pair; None:
        as ``[excitation]`` states, a sign pair when ``sign_pair_gap_s > 0``)."""
        from groundtune.core.identify import IdentifyOptions

        i, e = self.identification, self.excitation
        pair = ((e["lead_s"], e["duration_s"], e["sign_pair_gap_s"])
                if e["sign_pair_gap_s"] > 0.0 else None) if flown is None else flown.sign_pair_s
        return IdentifyOptions(band_hz=(float(i["band_hz"][0]), float(i["band_hz"][1])),
                               sign_pair_s=pair, df_hz=i["df_hz"], tau_s=tau_s,
                               metric_set=i["metric_set"],
                               coloured=i["coloured"], covariance=i["covariance"],
                               method=i["method"],
                               channels=tuple(c.strip() for c in i["channels"].split(",")))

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
    _no_unknown(raw, known, source, "top level")
    sec = {name: _section(raw.get(name, {}), keys, f"{source}: [{name}]")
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


def _no_unknown(table: Mapping[str, Any], known: set[str], source: str, where: str) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {unknown[0]!r} in {where}; valid keys: "
                            + ", ".join(sorted(known)))


def _section(table: Any, keys: Mapping[str, _Key], where: str) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where} must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; valid keys: "
                            + ", ".join(keys))
    out: dict[str, Any] = {}
    for name, rule in keys.items():
        if name not in table:
            if rule.default is _REQUIRED:
                raise ScenarioError(f"{where} {name}: required key missing")
            out[name] = rule.default
        else:
            out[name] = _value(table[name], rule, f"{where} {name}")
    return out


def _value(value: Any, rule: _Key, where: str) -> Any:
    if rule.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool) and rule.kind is not bool:
        raise ScenarioError(f"{where} = {value!r}: expected {_kind_name(rule)}")
    if not isinstance(value, rule.kind):
        raise ScenarioError(f"{where} = {value!r}: expected {_kind_name(rule)}")
    if rule.choices is not None and value not in rule.choices:
        raise ScenarioError(f"{where} = {value!r}; valid: {', '.join(map(str, rule.choices))}")
    if isinstance(value, list):
        return _float_list(value, rule, where)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        _range(value, rule, where)
    return value


def _kind_name(rule: _Key) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
             list: "an array"}
    kinds = rule.kind if isinstance(rule.kind, tuple) else (rule.kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _float_list(value: list[Any], rule: _Key, where: str) -> list[float]:
    if rule.length is not None and len(value) != rule.length:
        raise ScenarioError(f"{where} = {value!r}: expected {rule.length} numbers")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected numbers")
    out = [float(v) for v in value]
    if not all(math.isfinite(v) and v >= 0.0 for v in out) or out != sorted(out) or (
            len(out) == 2 and out[0] == out[1]):
        raise ScenarioError(f"{where} = {value!r}: expected increasing non-negative numbers")
    return out


def _range(value: float, rule: _Key, where: str) -> None:
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(f"{where} = {value!r}: must be finite")
    lo_ok = rule.lo is None or (x > rule.lo if rule.open_lo else x >= rule.lo)
    hi_ok = rule.hi is None or x <= rule.hi
    if not (lo_ok and hi_ok):
        lo = "-inf" if rule.lo is None else f"{rule.lo:g}"
        hi = "inf" if rule.hi is None else f"{rule.hi:g}"
        raise ScenarioError(f"{where} = {value!r} out of range {'(' if rule.open_lo else '['}"
                            f"{lo}, {hi}]")


def _gains(table: Any, source: str) -> tuple[GainSpec, ...]:
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError(f"{source}: [gains] needs at least one [gains.<PARAMETER>] table")
    out = []
    for name, entry in table.items():
        where = f"{source}: [gains.{name}]"
        v = _section(entry, GAIN_KEYS, where)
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
    _no_unknown(table, set(valid), source, f"[metrics] (metric set {metric_set!r})")
    out = []
    for name, entry in table.items():
        v = _section(entry, METRIC_KEYS, f"{source}: [metrics.{name}]")
        out.append(MetricSpec(str(name), v["target"], v["threshold"]))
    return tuple(out)


def _sitl(table: Any, source: str) -> dict[str, float]:
    """The ``[sitl]`` table as numbers; its keys are checked by the simulator (module doc)."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{source}: [sitl] must be a table")
    out: dict[str, float] = {}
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
    if e["sign_pair_from"] > 1 and e["source"] != "onboard":
        raise ScenarioError(f"{source}: [excitation] sign_pair_from > 1 needs source = onboard "
                            "(the ground-streamed stick plays the scenario's one signal)")
    if i["band_hz"][0] <= 0.0:
        raise ScenarioError(f"{source}: [identification] band_hz = {i['band_hz']!r}: the lower "
                            "edge must be > 0")
    if s["tau_min_s"] >= s["tau_max_s"]:
        raise ScenarioError(f"{source}: [safety] tau_min_s must be < tau_max_s")
