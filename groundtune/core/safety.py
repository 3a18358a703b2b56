"""Safety checks: gain bounds, step limits, predicted stability, estimate plausibility.

Every gain write of a session passes :func:`check_update` first (bounds, maximum step from the
reference gains, and, when an identified model is available, the predicted closed loop); every
identification passes :func:`check_estimate` before the tuner may use it. Failures come back
as a :class:`SafetyVerdict` with reasons (``require_*`` raise ``UnsafeGains`` /
``EstimateRejected``). The checks are independent of the tuner's own limiting on purpose: a
bug in a strategy must not reach the vehicle.

The closed-loop prediction is structure-agnostic when the scenario declares how the gains
enter the loop (:mod:`groundtune.core.placement`); otherwise it falls back to the linear
prediction gamma(k) ~ gamma(k0) + S (k - k0) from a measured sensitivity, and otherwise to
bounds and step only. With the identified equivalent delay (or a stated actuator lag), the loop
is also checked with the delay and the vehicle's actuator lag in it (:mod:`groundtune.core.
margins`): stable, and gain and phase margins at least the scenario's minimum; a refusal names
the margin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.margins import LoopMargins, loop_margins
from groundtune.core.placement import FeedbackTerm, LinearModel, predict_loop
from groundtune.core.tuner_types import MetricEstimate, Observation, Sensitivity
from groundtune.errors import EstimateRejected, ScenarioError, UnsafeGains

__all__ = [
    "SafetyLimits",
    "SafetyVerdict",
    "check_update",
    "require_safe",
    "check_estimate",
    "require_plausible",
]

FloatArray = NDArray[np.float64]

#: Plausible ranges per metric name (physical limits for a short period), inclusive.
_METRIC_RANGES: dict[str, tuple[float, float]] = {
    "zeta": (0.0, 5.0),
    "omega_n": (0.05, 100.0),
    "omega_n_rad_s": (0.05, 100.0),
}


@dataclass(frozen=True)
class SafetyLimits:
    """Limits from the scenario (per-gain tuples in gain order).

    Attributes
    ----------
    gain_names : parameter names; lower, upper : absolute bounds; max_step : per update.
    min_zeta : smallest predicted damping ratio accepted for an update.
    max_pole_real_rad_s : every predicted pole must have a real part below this [rad/s].
    max_rel_sigma : an estimate whose sigma exceeds this fraction of |value| is rejected.
    min_input_rms_rad : an estimate from a window with less stick rms is rejected [rad].
    tau_range_s : plausible equivalent delay range [s].
    min_gain_margin_db, min_phase_margin_deg : smallest margins of the loop with the identified
        delay and the actuator lag accepted for an update [dB], [deg].
    actuator_tau_s : the elevator actuator's first-order lag [s] (the vehicle profile's
        ``actuator_tau_s``, or the scenario's ``[safety] actuator_tau_s``): the part of the
        identified equivalent delay that is a lag, and the loop's lag when the identified delay
        is shorter or absent (0: all of the delay a pure delay, no lag of its own).
    identified_band_rad_s : the identification band [rad/s]; an estimate with a short-period
        pole slower than its lower edge was not identified by the data in the band (in
        turbulence: an overdamped pair with a slow real pole, measured) and is rejected.
    """

    gain_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    max_step: tuple[float, ...]
    min_zeta: float = 0.15
    max_pole_real_rad_s: float = -0.1
    max_rel_sigma: float = 0.5
    min_input_rms_rad: float = 0.0
    tau_range_s: tuple[float, float] = (0.0, 0.5)
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 45.0
    actuator_tau_s: float = 0.0
    identified_band_rad_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        n = len(self.gain_names)
        for name in ("lower", "upper", "max_step"):
            if len(getattr(self, name)) != n:
                raise ScenarioError(f"SafetyLimits.{name} needs {n} values")
        if any(s <= 0 for s in self.max_step):
            raise ScenarioError(f"max_step must be > 0, got {self.max_step}")


@dataclass(frozen=True)
class SafetyVerdict:
    """Outcome of a check.

    Attributes
    ----------
    ok : True when nothing failed.
    reasons : one sentence per failed check.
    predicted_metrics : metrics predicted at the new gains (None if not predicted).
    predicted_poles : predicted closed-loop poles [rad/s] (None if no model).
    margins : the loop with its delay and actuator lag (None without a model and a delay).
    """

    ok: bool
    reasons: tuple[str, ...]
    predicted_metrics: FloatArray | None = None
    predicted_poles: NDArray[np.complex128] | None = None
    margins: LoopMargins | None = None


def _bounds_and_step(limits: SafetyLimits, reference: Sequence[float],
                     gains: Sequence[float], step_limited: bool) -> list[str]:
    reasons: list[str] = []
    for i, name in enumerate(limits.gain_names):
        k, k0 = float(gains[i]), float(reference[i])
        if not math.isfinite(k):
            reasons.append(f"{name} = {k!r} is not finite")
            continue
        if not limits.lower[i] <= k <= limits.upper[i]:
            reasons.append(f"{name} = {k:.6g} outside [{limits.lower[i]:.6g}, "
                           f"{limits.upper[i]:.6g}]")
        if step_limited and abs(k - k0) > limits.max_step[i] * (1.0 + 1e-9):
            reasons.append(f"{name} step {k - k0:+.6g} from {k0:.6g} exceeds the maximum "
                           f"{limits.max_step[i]:.6g}")
    return reasons


def _loop_reasons(limits: SafetyLimits, names: Sequence[str], metrics: FloatArray,
                  poles: NDArray[np.complex128] | None) -> list[str]:
    reasons: list[str] = []
    if poles is not None and np.any(np.real(poles) >= limits.max_pole_real_rad_s):
        reasons.append(f"predicted closed loop not stable enough: poles {np.round(poles, 3)} "
                       f"(need real part < {limits.max_pole_real_rad_s} rad/s)")
    for name, value in zip(names, metrics, strict=True):
        if not math.isfinite(float(value)):
            if poles is not None or name in _METRIC_RANGES:
                reasons.append(f"predicted {name} is not finite")
            continue
        lo, hi = _METRIC_RANGES.get(name, (-math.inf, math.inf))
        if name == "zeta":
            lo = max(lo, limits.min_zeta)
        if not lo <= float(value) <= hi:
            reasons.append(f"predicted {name} = {float(value):.4g} outside [{lo:.4g}, {hi:.4g}]")
    return reasons


def _margin_reasons(limits: SafetyLimits, m: LoopMargins) -> list[str]:
    with_delay = (f"with the {1e3 * m.delay_s:.0f} ms delay and the "
                  f"{1e3 * m.actuator_tau_s:.0f} ms actuator lag")
    if np.any(np.real(m.poles) >= limits.max_pole_real_rad_s):
        worst = m.poles[int(np.argmax(np.real(m.poles)))]
        return [f"predicted closed loop unstable {with_delay} (pole {worst:.3g} rad/s; "
                f"need real part < {limits.max_pole_real_rad_s} rad/s), though stable without"]
    reasons = []
    if m.gain_margin_db < limits.min_gain_margin_db:
        reasons.append(f"gain margin {m.gain_margin_db:.1f} dB at {m.gain_crossover_rad_s:.1f} "
                       f"rad/s {with_delay} below the minimum {limits.min_gain_margin_db:g} dB")
    if m.phase_margin_deg < limits.min_phase_margin_deg:
        reasons.append(f"phase margin {m.phase_margin_deg:.1f} deg at "
                       f"{m.phase_crossover_rad_s:.1f} rad/s {with_delay} below the minimum "
                       f"{limits.min_phase_margin_deg:g} deg")
    return reasons


def check_update(
    limits: SafetyLimits,
    reference: Sequence[float],
    gains: Sequence[float],
    *,
    step_limited: bool = True,
    model: LinearModel | None = None,
    model_gains: Sequence[float] | None = None,
    feedback: Sequence[FeedbackTerm] | None = None,
    metrics: MetricEstimate | None = None,
    sensitivity: Sensitivity | None = None,
    delay_s: float | None = None,
) -> SafetyVerdict:
    """Check a gain write before it is sent.

    Parameters
    ----------
    limits : scenario limits.
    reference : gains the step is measured from (the current baseline).
    gains : proposed gains.
    step_limited : False for the first write of a session (the operator's start gains).
    model, model_gains, feedback : identified model, the gains it was flown at and how the
        gains enter the loop: predict the closed loop at ``gains``.
    metrics, sensitivity : without a model, predict gamma linearly from a measured S.
    delay_s : the identified equivalent delay [s]; with a model, the loop is checked with it
        and the vehicle's actuator lag ``limits.actuator_tau_s`` (the lag is the part of the
        delay it covers; the rest is a pure delay; without a delay, the lag alone).
    """
    reasons = _bounds_and_step(limits, reference, gains, step_limited)
    pred_m: FloatArray | None = None
    poles: NDArray[np.complex128] | None = None
    if model is not None and feedback is not None and model_gains is not None:
        names = metrics.names if metrics is not None else ("zeta", "omega_n_rad_s")
        loop = predict_loop(model, feedback, model_gains, gains, names)
        pred_m, poles = loop.metrics, loop.poles
        reasons += _loop_reasons(limits, names, pred_m, poles)
        if (delay_s is not None or limits.actuator_tau_s > 0.0) and not reasons:
            margins = loop_margins(model, feedback, model_gains, gains,
                                   delay_s=0.0 if delay_s is None else delay_s,
                                   actuator_tau_s=limits.actuator_tau_s)
            reasons += _margin_reasons(limits, margins)
            return SafetyVerdict(not reasons, tuple(reasons), pred_m, poles, margins)
    elif metrics is not None and sensitivity is not None:
        dk = np.asarray(gains, dtype=np.float64) - np.asarray(sensitivity.gains)
        pred_m = metrics.values + sensitivity.matrix @ dk
        reasons += _loop_reasons(limits, metrics.names, pred_m, None)
    return SafetyVerdict(not reasons, tuple(reasons), pred_m, poles)


def require_safe(verdict: SafetyVerdict) -> None:
    """Raise :class:`UnsafeGains` listing every reason when the verdict is not ok."""
    if not verdict.ok:
        raise UnsafeGains("gain update refused: " + "; ".join(verdict.reasons))


def check_estimate(limits: SafetyLimits, obs: Observation) -> SafetyVerdict:
    """Plausibility of one identified maneuver (excitation, finiteness, physical ranges)."""
    reasons: list[str] = []
    m = obs.metrics
    if not (np.all(np.isfinite(m.values)) and np.all(np.isfinite(m.cov))):
        reasons.append(f"metrics or covariance not finite: {m.values.tolist()}")
    elif np.any(np.diag(m.cov) <= 0.0):
        reasons.append("metric covariance has non-positive variances")
    else:
        rel = m.sigma / np.maximum(np.abs(m.values), 1e-12)
        for name, r in zip(m.names, rel, strict=True):
            if r > limits.max_rel_sigma:
                reasons.append(f"{name} too uncertain (sigma {100 * r:.0f} % of the value, "
                               f"limit {100 * limits.max_rel_sigma:.0f} %): too little excitation?")
        for name, value in zip(m.names, m.values, strict=True):
            lo, hi = _METRIC_RANGES.get(name, (-math.inf, math.inf))
            if not lo <= float(value) <= hi:
                reasons.append(f"{name} = {float(value):.4g} is non-physical "
                               f"(valid range [{lo:.4g}, {hi:.4g}])")
    if obs.input_rms_rad is not None and obs.input_rms_rad < limits.min_input_rms_rad:
        reasons.append(f"stick rms {obs.input_rms_rad:.3g} rad below the minimum "
                       f"{limits.min_input_rms_rad:.3g} rad: too little excitation")
    if obs.tau_s is not None and not limits.tau_range_s[0] <= obs.tau_s <= limits.tau_range_s[1]:
        reasons.append(f"delay {obs.tau_s:.4g} s outside {limits.tau_range_s} s")
    if obs.model is not None and not np.all(np.isfinite(obs.model.a_matrix)):
        reasons.append("identified model is not finite")
    elif obs.model is not None and limits.identified_band_rad_s is not None:
        reasons += _below_band(np.asarray(obs.model.a_matrix, dtype=np.float64),
                               limits.identified_band_rad_s[0])
    return SafetyVerdict(not reasons, tuple(reasons))


def _below_band(a: FloatArray, band_lo_rad_s: float) -> list[str]:
    """A short-period pole slower than the band's lower edge (for a complex pair: omega_n)."""
    if a.shape != (2, 2):
        return []
    poles = np.linalg.eigvals(a)
    slowest = float(np.min(np.abs(poles)))
    if slowest >= band_lo_rad_s:
        return []
    det = float(np.linalg.det(a))
    wn = f"omega_n {math.sqrt(det):.3g} rad/s, " if det > 0.0 else ""
    return [f"identified short period ({wn}poles {np.round(poles, 2)}) has a pole of "
            f"{slowest:.3g} rad/s below the identification band (from {band_lo_rad_s:.3g} "
            "rad/s): not identified by the maneuver (gusts?)"]


def require_plausible(limits: SafetyLimits, obs: Observation) -> None:
    """Raise :class:`EstimateRejected` when :func:`check_estimate` fails."""
    verdict = check_estimate(limits, obs)
    if not verdict.ok:
        raise EstimateRejected("estimate rejected: " + "; ".join(verdict.reasons))
