"""The scenario schema: every key of a scenario file, its type, default, range and choices
(:data:`SCHEMA`, :data:`GAIN_KEYS`, :data:`METRIC_KEYS`), and the checks that turn one TOML
table into checked values (:func:`section`). Read by the one loader,
:mod:`groundtune.session.scenario`; documented in ``scenarios/README.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from groundtune.core.strategies.registry import STRATEGIES
from groundtune.errors import ScenarioError

__all__ = ["SCHEMA", "GAIN_KEYS", "METRIC_KEYS", "LOES_STATES", "REQUIRED", "Key", "section",
           "no_unknown"]

#: State order of the short-period LOES (``core.loes``): what ``feedback_state`` may name.
LOES_STATES: dict[str, int] = {"alpha": 0, "q": 1}

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One key of the schema: type, default, range (open/closed), choices."""

    kind: type | tuple[type, ...]
    default: Any = REQUIRED
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    choices: tuple[Any, ...] | None = None
    length: int | None = None
    doc: str = ""


def _f(default: Any = REQUIRED, lo: float | None = None, hi: float | None = None,
       open_lo: bool = False, doc: str = "") -> Key:
    return Key(float, default, lo, hi, open_lo, doc=doc)


def _c(default: Any, *choices: str, doc: str = "") -> Key:
    return Key(str, default, choices=choices, doc=doc)


#: The schema: section -> key -> rule. ``gains.<PARAM>`` and ``metrics.<name>`` are tables of
#: :data:`GAIN_KEYS` and :data:`METRIC_KEYS`. ``[sitl]`` is kept as data (numbers): its keys
#: are the simulator's and are checked where the simulator runs
#: (``sitl_bridge.scenario_sim.sim_config_from_tables``), so that the live path never imports
#: sitl_bridge.
SCHEMA: dict[str, dict[str, Key]] = {
    "scenario": {"name": Key(str), "description": Key(str, "")},
    "vehicle": {"profile": Key(str, "sitl"), "airframe": Key(str, "ultrastick120"),
                # real autopilots (groundtune.session.autopilot_link)
                "mode": Key(str, "", doc="flight mode set for the session ('' = leave it)"),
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
        "sign_pair_from": Key(int, 1, 1, 200, doc="with sign_pair_gap_s > 0: the first "
                               "maneuver (1-based) flown as a sign pair; those before it play "
                               "u once"),
        "preroll_s": _f(0.0, 0.0, 120.0, doc="0: off; > 0: a multisine flown once (no sign "
                        "pair) plays its period's last preroll_s after the quiet lead and is "
                        "identified on exactly the period (frequency_response)"),
        "preroll_lead_s": _f(None, 0.0, 30.0, doc="omit: lead_s; the quiet lead of a "
                             "pre-rolled maneuver (>= 0.2 s), e.g. lead_s - preroll_s to keep "
                             "its length"),
        "preroll_tail_s": _f(None, 0.0, 30.0, doc="omit: tail_s; the tail of a pre-rolled "
                             "maneuver (its period's response does not use it)"),
    },
    "identification": {
        "band_hz": Key(list, [0.1, 2.0], length=2),
        "df_hz": _f(None, 0.0, 10.0, open_lo=True),
        "metric_set": Key(str, "zeta_wn"),
        "coloured": Key(bool, False),
        "covariance": _c("residual", "residual", "sensor", "residual_local"),
        # equation_error stays the default until the frequency-response method meets the
        # invariance target of issue #14 (bench/invariance.py); scenarios opt in by key
        "method": _c("equation_error", "equation_error", "frequency_response",
                     doc="equation_error (the paper's) or frequency_response (input-referenced "
                         "responses, equivalent-system match, no vane needed)"),
        "channels": Key(str, "q,az",
                         doc="outputs of the frequency-response match: q with az and/or alpha"),
    },
    "strategy": {
        "name": _c("paper", *STRATEGIES,
                   doc="a strategy of groundtune.core.strategies.registry; paper with "
                       "[stop] rule = statistical is the statistical strategy"),
        "differences": _c("backward", "backward", "central"),
        "sensitivity_update": _c("perturb", "perturb", "broyden", "reuse"),
        "first_update": _c("pole_placement", "pole_placement", "none"),
        "hold_tau": Key(bool, True),
        "floor_sigma": _f(4.0, 0.0, 100.0),
        "max_maneuvers": Key(int, 12, 1, 200),
        "band_sigma": _f(2.0, 0.0, 10.0, open_lo=True,
                         doc="stop band half-width [sigma] (statistical, model_based)"),
        # model_based only (groundtune.core.strategies.model_based)
        "band_floor": _f(0.0, 0.0, 1.0,
                         doc="relative one-sigma floor of the stop bands, a fraction of each "
                             "metric's target, added in quadrature (0: off; below the "
                             "thresholds, checked against them by TunerConfig)"),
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
        "joint_serial_lags": Key(int, 4, 1, 50,
                                 doc="lags of joint_serial = hac's Bartlett kernel"),
        "structural_width": _f(0.0, 0.0, 10.0,
                               doc="0: off; > 0: the structural mode (model_based), the "
                                   "relative error of the loop structure's predicted change"),
        "structural_min_support": _f(1.5, 1.0, 100.0,
                                     doc="maneuvers' worth of data the structural stop needs"),
        "structural_prediction": _c("poles", "poles", "measured",
                                    doc="the structural mode's predicted change: the delayed "
                                        "loop's slow poles or the measured response re-closed "
                                        "(groundtune.core.measured_reclose)"),
    },
    "stop": {"rule": _c("threshold", "threshold", "statistical")},
    "seeds": {"sim": Key(int, 0, 0, 2**63 - 1), "excitation": Key(int, 0, 0, 2**63 - 1)},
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
        "max_rejects": Key(int, 2, 0, 20),
    },
}

GAIN_KEYS: dict[str, Key] = {
    "start": _f(None, doc="value of maneuver 1; omitted: the vehicle's current value"),
    "min": _f(), "max": _f(),
    "max_step": _f(REQUIRED, 0.0, None, open_lo=True),
    "perturbation": _f(0.10, 0.0, 1.0, open_lo=True),
    "perturbation_floor": _f(0.0, 0.0, None),
    "perturbation_max": _f(None, 0.0, None, open_lo=True,
                           doc="largest absolute perturbation; omitted: max_step"),
    "feedback_state": Key(str, None, choices=tuple(LOES_STATES)),
    "feedback_sign": _f(-1.0, -1.0, 1.0),
}

METRIC_KEYS: dict[str, Key] = {
    "target": _f(),
    "threshold": _f(0.02, 0.0, 1.0, open_lo=True),
}


def no_unknown(table: Mapping[str, Any], known: set[str], source: str, where: str) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {unknown[0]!r} in {where}; valid keys: "
                            + ", ".join(sorted(known)))


def section(table: Any, keys: Mapping[str, Key], where: str) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where} must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; valid keys: "
                            + ", ".join(keys))
    out: dict[str, Any] = {}
    for name, rule in keys.items():
        if name not in table:
            if rule.default is REQUIRED:
                raise ScenarioError(f"{where} {name}: required key missing")
            out[name] = rule.default
        else:
            out[name] = _value(table[name], rule, f"{where} {name}")
    return out


def _value(value: Any, rule: Key, where: str) -> Any:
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


def _kind_name(rule: Key) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
             list: "an array"}
    kinds = rule.kind if isinstance(rule.kind, tuple) else (rule.kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _float_list(value: list[Any], rule: Key, where: str) -> list[float]:
    if rule.length is not None and len(value) != rule.length:
        raise ScenarioError(f"{where} = {value!r}: expected {rule.length} numbers")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ScenarioError(f"{where} = {value!r}: expected numbers")
    out = [float(v) for v in value]
    if not all(math.isfinite(v) and v >= 0.0 for v in out) or out != sorted(out) or (
            len(out) == 2 and out[0] == out[1]):
        raise ScenarioError(f"{where} = {value!r}: expected increasing non-negative numbers")
    return out


def _range(value: float, rule: Key, where: str) -> None:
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
