"""The run record of one in-process tuning session, and its JSON form.

:class:`RunRecord` is everything a session produced and what the truth says about it;
:meth:`RunRecord.to_dict` / :func:`record_from_dict` are its JSON lines (NaN as null).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from groundtune.errors import ScenarioError

__all__ = ["EstimateRecord", "RunRecord", "within", "record_from_dict", "jsonable"]


@dataclass(frozen=True)
class EstimateRecord:
    """One accepted maneuver: what was flown, what was identified, and the truth there.

    Attributes
    ----------
    index : 0-based maneuver number; role : ``baseline``, ``perturbation`` or ``update``.
    gains : gains flown (scenario gain order, SI).
    metrics, metrics_sigma : identified metrics and their standard deviations (SI).
    metrics_cov : row-major flattened (m x m) covariance R.
    tau_s, tau_se_s : delay used and its standard error [s] (se 0 when held).
    theta, theta_sigma : LOES parameters and their standard deviations.
    truth_metrics, truth_theta : the oracle at ``gains`` (empty when not computed or failed).
    attempts : excitations flown for this maneuver (1 + rejections).
    airspeed_m_s : measured airspeed at the start and the end of the window [m/s] (the flight
        condition the estimate was made at; the truth is at the trim airspeed).
    """

    index: int
    role: str
    gains: tuple[float, ...]
    metrics: tuple[float, ...]
    metrics_sigma: tuple[float, ...]
    metrics_cov: tuple[float, ...]
    tau_s: float
    tau_se_s: float
    theta: tuple[float, ...]
    theta_sigma: tuple[float, ...]
    truth_metrics: tuple[float, ...] = ()
    truth_theta: tuple[float, ...] = ()
    attempts: int = 1
    airspeed_m_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class RunRecord:
    """Everything one in-process tuning session produced (JSON-able via :meth:`to_dict`).

    Attributes
    ----------
    scenario, strategy, seed : what was run.
    state, converged, reason, stop_reason : how it ended (``stop_reason`` None if interrupted).
    maneuvers : excitations flown (rejected ones included); maneuvers_used : accepted ones.
    flight_s : seconds of maneuver data flown (the excitations' windows) [s].
    vehicle_s : vehicle time at the end of the session [s].
    gain_names, metric_names, targets, thresholds : the problem (SI, relative thresholds).
    final_gains : the tuned gains (the stop's gains; the last reference when interrupted).
    gain_sigma : standard deviations of ``final_gains`` from cov(k) = M^-1 of the last
        Gauss-Newton step (NaN when none was taken).
    final_metrics, final_sigma : the (pooled) estimate at ``final_gains`` (NaN if none).
    final_theta, final_theta_sigma : LOES of the last accepted maneuver at ``final_gains``.
    tau_s, tau_se_s : the delay estimated on maneuver 1 [s].
    truth_metrics, truth_theta : the oracle at ``final_gains``.
    truth_tau_s : the oracle's delay at the start gains [s].
    truth_target_gains : gains where the oracle meets the targets exactly (empty if unknown).
    theta_names : LOES parameter names.
    estimates : every accepted maneuver, in order.
    rejections : (maneuver index, reason) of every rejected estimate.
    refusals : reasons of safety refusals of a gain update.
    vehicle_gains : gains on the vehicle at the end (restored ones after a revert).
    wall_s : wall-clock time of the session [s].
    """

    scenario: str
    strategy: str
    seed: int
    state: str
    converged: bool
    reason: str
    stop_reason: str | None
    maneuvers: int
    maneuvers_used: int
    flight_s: float
    vehicle_s: float
    gain_names: tuple[str, ...]
    metric_names: tuple[str, ...]
    targets: tuple[float, ...]
    thresholds: tuple[float, ...]
    final_gains: tuple[float, ...]
    gain_sigma: tuple[float, ...]
    final_metrics: tuple[float, ...]
    final_sigma: tuple[float, ...]
    final_theta: tuple[float, ...]
    final_theta_sigma: tuple[float, ...]
    tau_s: float
    tau_se_s: float
    truth_metrics: tuple[float, ...]
    truth_theta: tuple[float, ...]
    truth_tau_s: float
    truth_target_gains: tuple[float, ...]
    theta_names: tuple[str, ...]
    estimates: tuple[EstimateRecord, ...] = field(default=())
    rejections: tuple[tuple[int, str], ...] = field(default=())
    refusals: tuple[str, ...] = field(default=())
    vehicle_gains: tuple[float, ...] = field(default=())
    wall_s: float = 0.0

    @property
    def truth_within(self) -> bool:
        """The oracle's metrics at the final gains are inside every threshold."""
        return within(self.truth_metrics, self.targets, self.thresholds)

    @property
    def success(self) -> bool:
        """Declared converged and the truth inside the threshold."""
        return self.converged and self.truth_within

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN as None, tuples as lists)."""
        out: dict[str, Any] = jsonable(asdict(self))
        return out


def within(values: ArrayLike, targets: ArrayLike, thresholds: ArrayLike) -> bool:
    """Every value finite and within its relative threshold of the target."""
    v, t, h = (np.asarray(x, dtype=np.float64).reshape(-1) for x in (values, targets, thresholds))
    if v.size != t.size or v.size == 0:
        return False
    return bool(np.all(np.isfinite(v)) and np.all(np.abs(v - t) <= h * np.abs(t)))


def record_from_dict(data: Mapping[str, Any]) -> RunRecord:
    """Rebuild a :class:`RunRecord` from :meth:`RunRecord.to_dict` output (e.g. a JSON line)."""
    d = {k: _untuple(v) for k, v in data.items()}
    d["estimates"] = tuple(
        EstimateRecord(**{k: _untuple(v) for k, v in e.items()}) for e in data.get("estimates", ()))
    d["rejections"] = tuple((int(i), str(r)) for i, r in data.get("rejections", ()))
    names = {f.name for f in fields(RunRecord)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ScenarioError(f"run record has unknown fields {unknown}; valid: {sorted(names)}")
    return RunRecord(**d)


def jsonable(value: Any) -> Any:
    """Nested dicts/lists/tuples with non-finite floats as None (strict JSON)."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _untuple(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_untuple(v) for v in value)
    return math.nan if value is None else value
