"""Vehicle profiles: which MAVLink field carries which signal, and how it becomes SI.

A :class:`VehicleProfile` is data (a TOML file under ``groundtune/profiles/``, read by
:mod:`groundtune.link.profiles` and parsed here from a plain dict). Each signal of the
catalogue (:data:`groundtune.core.signals.SIGNALS`) has a :class:`SignalSource`:
``message.field`` (optionally an array ``index`` and a ``match`` on other fields, e.g.
NAMED_VALUE_INT name "EXC_ID"), the vehicle-time field of the message, and either a linear
conversion ``si = raw * scale + offset`` or a PWM calibration (:class:`PwmCalibration`) whose
MIN/TRIM/MAX come from vehicle parameters. A profile may declare a signal ``missing`` with the
reason; :meth:`VehicleProfile.require` then refuses, naming it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, cast, get_args

import numpy as np
from numpy.typing import NDArray

from groundtune.core.signals import SIGNALS
from groundtune.errors import DataError, ScenarioError
from groundtune.protocol.param_messages import Encoding

__all__ = [
    "PwmCalibration",
    "SignalSource",
    "VehicleProfile",
    "profile_from_dict",
    "pwm_to_angle",
    "PWM_VALID_US",
]

FloatArray = NDArray[np.float64]

PWM_VALID_US: tuple[float, float] = (500.0, 2500.0)  # outside: channel unset / invalid sample

_TIME_UNITS: dict[str, float] = {"time_usec": 1e-6, "time_boot_ms": 1e-3, "": 0.0}


@dataclass(frozen=True)
class PwmCalibration:
    """PWM [µs] -> angle [rad], piecewise linear about TRIM.

    ``min``/``trim``/``max``/``range_deg`` name vehicle parameters (or are numbers);
    ``reversed`` optionally names a 0/1 parameter that flips the sign; ``sign`` is the sign of the
    angle for PWM above TRIM (-1: above trim is nose up, i.e. negative elevator command).
    """

    min: str | float
    trim: str | float
    max: str | float
    range_deg: str | float
    sign: float = -1.0
    reversed: str | None = None

    def param_names(self) -> list[str]:
        names = [v for v in (self.min, self.trim, self.max, self.range_deg) if isinstance(v, str)]
        return names + ([self.reversed] if self.reversed else [])


@dataclass(frozen=True)
class SignalSource:
    """Where one signal comes from and how it becomes SI."""

    message: str
    field: str
    time_field: str = ""
    index: int | None = None
    scale: float = 1.0
    offset: float = 0.0
    match: tuple[tuple[str, str | float], ...] = ()
    pwm: PwmCalibration | None = None

    @property
    def time_scale(self) -> float:
        """Seconds per unit of ``time_field`` (0: the message has no time of its own)."""
        return _TIME_UNITS[self.time_field]


@dataclass(frozen=True)
class VehicleProfile:
    """A vehicle's MAVLink mapping (see the module doc)."""

    name: str
    description: str
    autopilot: str
    param_encoding: Encoding
    system_id: int
    component_id: int
    sources: Mapping[str, SignalSource]
    missing: Mapping[str, str] = field(default_factory=dict)
    streams_hz: Mapping[str, float] = field(default_factory=dict)
    defaults: Mapping[str, float] = field(default_factory=dict)
    limits_rad: Mapping[str, float] = field(default_factory=dict)
    link_budget_bps: float | None = None  # default --link-budget (the vehicle's radio)
    actuator_tau_s: float = 0.0  # elevator first-order lag [s] (safety gate; 0 = not stated)

    def require(self, names: Iterable[str]) -> None:
        """Raise :class:`DataError` naming the first signal this vehicle cannot provide."""
        for name in names:
            if name in self.sources:
                continue
            why = self.missing.get(name, "no source for it in the profile")
            raise DataError(
                f"signal {name} ({SIGNALS[name].description if name in SIGNALS else '?'}) is not "
                f"available from vehicle profile {self.name!r}: {why}"
            )

    def calibration_params(self) -> list[str]:
        """Vehicle parameters the conversions need (read them from the vehicle)."""
        out: list[str] = []
        for src in self.sources.values():
            if src.pwm is not None:
                out += [n for n in src.pwm.param_names() if n not in out]
        return out

    def messages(self) -> set[str]:
        return {s.message for s in self.sources.values()}

    def convert(self, name: str, raw: FloatArray, params: Mapping[str, float]) -> FloatArray:
        """Raw field values of signal ``name`` -> SI; invalid PWM samples become NaN."""
        src = self.sources[name]
        if src.pwm is None:
            return np.asarray(raw, dtype=np.float64) * src.scale + src.offset
        try:
            return pwm_to_angle(raw, src.pwm, self._lookup(params))
        except DataError as err:
            raise DataError(f"profile {self.name!r} (parameter values decoded "
                            f"{self.param_encoding}), signal {name} ({src.message}."
                            f"{src.field}): {err}") from err

    def _lookup(self, params: Mapping[str, float]) -> Mapping[str, float]:
        merged = dict(self.defaults)
        merged.update(params)
        return merged


def _value(v: str | float, params: Mapping[str, float]) -> float:
    if isinstance(v, str):
        if v not in params:
            raise DataError(f"calibration parameter {v} is unknown (not read, no default)")
        return float(params[v])
    return float(v)


def pwm_to_angle(
    pwm_us: FloatArray, cal: PwmCalibration, params: Mapping[str, float]
) -> FloatArray:
    """Angle [rad] of PWM samples by ``cal`` with parameter values ``params``."""
    lo, trim, hi = (_value(v, params) for v in (cal.min, cal.trim, cal.max))
    if not lo < trim < hi:
        got = ", ".join(f"{k} {v} = {x:g}" if isinstance(v, str) else f"{k} {x:g} (fixed)"
                        for k, v, x in zip(("min", "trim", "max"), (cal.min, cal.trim, cal.max),
                                           (lo, trim, hi), strict=True))
        raise DataError(f"PWM calibration needs min < trim < max, got {got}: are these the "
                        "vehicle's parameters for this channel (or the wrong profile)?")
    span = math.radians(_value(cal.range_deg, params))
    sign = cal.sign
    if cal.reversed is not None and _value(cal.reversed, params) not in (0.0, -0.0):
        sign = -sign
    p = np.asarray(pwm_us, dtype=np.float64)
    frac = np.where(p >= trim, (p - trim) / (hi - trim), (p - trim) / (trim - lo))
    out = sign * frac * span
    bad = (p < PWM_VALID_US[0]) | (p > PWM_VALID_US[1])
    return np.where(bad, np.nan, out)


# ---------------------------------------------------------------------------------------------
# Parsing a profile from its TOML dict

_PROFILE_KEYS = {"name", "description", "autopilot", "param_encoding", "system_id",
                 "component_id", "signals", "missing", "streams", "defaults", "limits_deg",
                 "link_budget_bps", "actuator_tau_s"}
_SOURCE_KEYS = {"message", "field", "time", "index", "scale", "offset", "match", "pwm"}
_PWM_KEYS = {"min", "trim", "max", "range_deg", "sign", "reversed"}


def _check_keys(where: str, got: Mapping[str, Any], allowed: set[str]) -> None:
    bad = sorted(set(got) - allowed)
    if bad:
        raise ScenarioError(f"{where}: unknown key(s) {bad}; valid: {sorted(allowed)}")


def _source_from_dict(where: str, d: Mapping[str, Any]) -> SignalSource:
    _check_keys(where, d, _SOURCE_KEYS)
    for key in ("message", "field"):
        if not isinstance(d.get(key), str):
            raise ScenarioError(f"{where}: {key!r} must be a string, got {d.get(key)!r}")
    time_field = d.get("time", "")
    if time_field not in _TIME_UNITS:
        raise ScenarioError(f"{where}: time {time_field!r} invalid; valid: {sorted(_TIME_UNITS)}")
    pwm = None
    if "pwm" in d:
        _check_keys(f"{where}.pwm", d["pwm"], _PWM_KEYS)
        try:
            pwm = PwmCalibration(**d["pwm"])
        except TypeError as err:
            raise ScenarioError(f"{where}.pwm: {err}; keys: {sorted(_PWM_KEYS)}") from err
    return SignalSource(
        message=d["message"], field=d["field"], time_field=time_field, index=d.get("index"),
        scale=float(d.get("scale", 1.0)), offset=float(d.get("offset", 0.0)),
        match=tuple(sorted(d.get("match", {}).items())), pwm=pwm,
    )


def profile_from_dict(d: Mapping[str, Any]) -> VehicleProfile:
    """Build and validate a profile from its TOML data; :class:`ScenarioError` names bad keys."""
    _check_keys("profile", d, _PROFILE_KEYS)
    name = str(d.get("name", "?"))
    signals = d.get("signals", {})
    bad = sorted((set(signals) | set(d.get("missing", {}))) - set(SIGNALS))
    if bad:
        raise ScenarioError(f"profile {name}: unknown signal(s) {bad}; valid: {sorted(SIGNALS)}")
    sources = {k: _source_from_dict(f"profile {name}: signals.{k}", v) for k, v in signals.items()}
    encoding = str(d.get("param_encoding", "c_cast"))
    if encoding not in get_args(Encoding):
        raise ScenarioError(f"profile {name}: param_encoding {encoding!r}; valid: c_cast, bytewise")
    return VehicleProfile(
        name=name, description=str(d.get("description", "")),
        autopilot=str(d.get("autopilot", "generic")), param_encoding=cast(Encoding, encoding),
        system_id=int(d.get("system_id", 1)), component_id=int(d.get("component_id", 1)),
        sources=sources, missing={k: str(v) for k, v in d.get("missing", {}).items()},
        streams_hz={k: float(v) for k, v in d.get("streams", {}).items()},
        defaults={k: float(v) for k, v in d.get("defaults", {}).items()},
        limits_rad={k: math.radians(float(v)) for k, v in d.get("limits_deg", {}).items()},
        link_budget_bps=_budget(name, d.get("link_budget_bps")),
        actuator_tau_s=_actuator_lag(name, d.get("actuator_tau_s", 0.0)),
    )


def _actuator_lag(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
        raise ScenarioError(f"profile {name}: actuator_tau_s {value!r}: must be the elevator "
                            "actuator's first-order lag time constant in seconds, 0 to 1")
    return float(value)


def _budget(name: str, value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ScenarioError(f"profile {name}: link_budget_bps {value!r}: must be a positive "
                            "number of bits per second (e.g. 40000 for a 57600-baud radio)")
    return float(value)
