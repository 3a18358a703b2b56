"""Gain tuning strategies: what to fly next, from what has been flown.

Theory of operation
-------------------
A strategy is data (:class:`TunerConfig`) plus two pure functions:

- ``decide(config, state) -> ManeuverPlan | Stop``: the next maneuver (its gains, role and the
  delay to hold in the identification) or the end of the session, computed from the history
  alone. Every decision is therefore reproducible from the record of observations, which is
  what makes a journal resumable and replayable.
- ``record(state, plan, observation) -> TunerState``: append one completed maneuver.

The ``paper`` strategy (J. Grauer, "A Learn-to-Fly Approach for Adaptively Tuning Flight
Control Systems", Eq. 8-12), as data-driven as the paper:

1. maneuver 1 at the start gains (role ``baseline``); its equivalent delay tau is held for
   every later identification;
2. optional first update by pole placement on the identified model (role ``update``);
3. around the current baseline gains k, perturb each gain in turn, backward (towards zero) by
   10 % of its value, with a floor sized from the metric uncertainty (role ``perturbation``);
   ``central`` differences fly a forward and a backward maneuver per gain;
4. sensitivity matrix S = d gamma / d k by finite differences; Gauss-Newton on
   J(k) = 1/2 nu' R^-1 nu + 1/2 ln|R|, nu = gamma_d - gamma(k):
   M = S' R^-1 S, dk = M^-1 S' R^-1 nu, cov(k) = M^-1, with the step scaled down so that no
   gain moves more than its ``max_step``, then clipped into the bounds (role ``update``);
5. after every baseline or update maneuver: stop when every metric is within its relative
   threshold of the target (``threshold`` rule), or when the +-2 sigma band of the estimate
   pooled over the maneuvers flown at the current gains lies inside the threshold
   (``statistical`` rule; while the point estimate is already inside but the band is not,
   the same gains are flown again to pool); stop after ``max_maneuvers`` in any case.

The perturbation floor: a finite difference over dk_i of two estimates with covariance R has
a signal-to-noise ratio ||R^-1/2 S_i|| |dk_i| / sqrt(2). The floor makes it at least
``floor_sigma``, using the best sensitivity known at the time (the last measured one, else
the one predicted by the identified model when the scenario declares the feedback structure),
and never less than the scenario's absolute floor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from groundtune.core.placement import (
    FeedbackTerm,
    LinearModel,
    place_gains,
    predicted_sensitivity,
)
from groundtune.errors import DataError, IdentificationError, ScenarioError

__all__ = [
    "Role",
    "MetricEstimate",
    "Observation",
    "TunerConfig",
    "ManeuverPlan",
    "Sensitivity",
    "GainProposal",
    "ManeuverRecord",
    "TunerState",
    "Stop",
    "Decision",
    "observation_from_identification",
    "decide",
    "record",
    "gauss_newton",
    "within_threshold",
    "band_within_threshold",
    "pooled_estimate",
    "finite_difference_sensitivity",
    "broyden_update",
    "placement_plan",
    "limited_proposal",
    "STRATEGIES",
]

FloatArray = NDArray[np.float64]
Role = Literal["baseline", "perturbation", "update"]
StopReason = Literal["converged", "statistical", "budget", "placement_failed"]

#: Strategy names: ``paper`` (this module) and ``model_based`` (:mod:`groundtune.core.joint`).
STRATEGIES = ("paper", "model_based")


@dataclass(frozen=True)
class MetricEstimate:
    """Metrics gamma with covariance R from one maneuver (or pooled).

    Attributes
    ----------
    names : metric names, e.g. ``("zeta", "omega_n_rad_s")``.
    values : (m,) values (SI: omega_n in rad/s).
    cov : (m, m) covariance R.
    """

    names: tuple[str, ...]
    values: FloatArray
    cov: FloatArray

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=np.float64).reshape(-1)
        c = np.asarray(self.cov, dtype=np.float64)
        if v.size != len(self.names) or c.shape != (v.size, v.size):
            raise DataError(
                f"metrics {self.names}: values {v.shape} and cov {c.shape} do not match")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "cov", c)

    @property
    def sigma(self) -> FloatArray:
        """(m,) standard deviations."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def select(self, names: Sequence[str]) -> MetricEstimate:
        """The sub-estimate for ``names``, in that order."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise DataError(f"metrics {missing} not estimated; available: {', '.join(self.names)}")
        idx = [self.names.index(n) for n in names]
        return MetricEstimate(tuple(names), self.values[idx], self.cov[np.ix_(idx, idx)])


@dataclass(frozen=True)
class Observation:
    """What the tuner needs from one identified maneuver.

    Attributes
    ----------
    metrics : gamma and R.
    tau_s, tau_se_s : equivalent delay and its standard error [s] (None if held/unknown).
    model : identified closed-loop model at the gains flown (for placement and safety).
    input_rms_rad : rms of the measured stick over the window [rad] (excitation check).
    theta, theta_cov : identified LOES parameters (6,) and their covariance (6, 6), in the
        order of ``groundtune.core.loes.THETA_NAMES`` (the ``model_based`` strategy's data).
    """

    metrics: MetricEstimate
    tau_s: float | None = None
    tau_se_s: float | None = None
    model: LinearModel | None = None
    input_rms_rad: float | None = None
    theta: FloatArray | None = None
    theta_cov: FloatArray | None = None


def observation_from_identification(ident: Any, input_rms_rad: float | None = None) -> Observation:
    """Build an :class:`Observation` from a ``groundtune.core.identify.Identification``.

    Duck-typed on the documented fields ``.metrics`` (names, values, cov), ``.delay`` (tau_s,
    se_s) and ``.loes`` (a_matrix, b_matrix).
    """
    m = ident.metrics
    metrics = MetricEstimate(tuple(m.names), np.asarray(m.values), np.asarray(m.cov))
    delay = getattr(ident, "delay", None)
    loes = getattr(ident, "loes", None)
    model = None if loes is None else LinearModel(loes.a_matrix, loes.b_matrix)
    return Observation(
        metrics,
        tau_s=None if delay is None else float(delay.tau_s),
        tau_se_s=None if delay is None else float(delay.se_s),
        model=model,
        input_rms_rad=input_rms_rad,
        theta=None if loes is None else np.asarray(loes.theta, dtype=np.float64),
        theta_cov=None if loes is None else np.asarray(loes.cov, dtype=np.float64),
    )


@dataclass(frozen=True)
class TunerConfig:
    """A strategy as data (all per-gain tuples in ``gain_names`` order).

    Attributes
    ----------
    gain_names : vehicle parameter names of the tuned gains.
    metric_names : metric names; targets and thresholds in the same order.
    targets : desired metric values gamma_d.
    thresholds : relative tolerance per metric (0.02 = 2 %).
    lower, upper : absolute gain bounds; max_step : largest change per update, per gain.
    perturbation_rel : backward perturbation as a fraction of the gain (0.10).
    perturbation_floor : absolute minimum perturbation per gain.
    perturbation_max : absolute maximum perturbation per gain (default: ``max_step``); caps
        the floor, which is sized from a possibly poor sensitivity guess.
    floor_sigma : minimum signal-to-noise ratio of a finite difference (see module doc).
    differences : ``"backward"`` (paper) or ``"central"``.
    sensitivity_update : after a Gauss-Newton update that did not converge, ``"perturb"``
        measures the sensitivity again around the new gains (the paper's procedure repeated);
        ``"broyden"`` corrects the last S by the rank-one (Broyden) update from the observed
        step and steps again at once, perturbing again only if the weighted error grew.
    stop : ``"threshold"`` (paper) or ``"statistical"``.
    first_update : ``"pole_placement"`` or ``"none"`` (go straight to perturbations).
    hold_tau : estimate tau on maneuver 1 only and hold it afterwards (paper).
    max_maneuvers : budget, including maneuver 1.
    feedback : how each gain enters the loop (data from the scenario), or None.
    strategy : ``"paper"`` (this module) or ``"model_based"`` (:mod:`groundtune.core.joint`);
        the fields below are the model_based strategy's only.
    metric_set : the identifier's metric set (``groundtune.core.metrics.METRIC_SETS``), the
        map theta -> gamma the joint model evaluates.
    band_sigma : half-width of the stop band in standard deviations (2).
    probe_scale : simultaneous perturbation length in max_step units (each gain at most its
        ``perturbation_max``) (0.5).
    lm_damping : initial Levenberg-Marquardt damping (Marquardt scaling) (0.01).
    scale_prior_dof : weight nu_0 (in degrees of freedom) of the reported covariances' scale
        in the joint fit's variance factor (``inf``: use the reported covariances as they are).
    locality : distance (in max_step units) at which the affine model's error is taken equal
        to a maneuver's noise (``inf``: a global affine model).
    trust_radius : largest Levenberg-Marquardt step length, in max_step units (0.7).
    """

    gain_names: tuple[str, ...]
    metric_names: tuple[str, ...]
    targets: tuple[float, ...]
    thresholds: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    max_step: tuple[float, ...]
    perturbation_rel: float = 0.10
    perturbation_floor: tuple[float, ...] = ()
    perturbation_max: tuple[float, ...] = ()
    floor_sigma: float = 4.0
    differences: Literal["backward", "central"] = "backward"
    sensitivity_update: Literal["perturb", "broyden", "reuse"] = "perturb"
    stop: Literal["threshold", "statistical"] = "threshold"
    first_update: Literal["pole_placement", "none"] = "pole_placement"
    hold_tau: bool = True
    max_maneuvers: int = 12
    feedback: tuple[FeedbackTerm, ...] | None = None
    strategy: Literal["paper", "model_based"] = "paper"
    metric_set: str = "zeta_wn"
    band_sigma: float = 2.0
    probe_scale: float = 0.5
    lm_damping: float = 1e-2
    scale_prior_dof: float = 2.0
    locality: float = 0.7
    trust_radius: float = 0.7

    def tau_hold(self, state: TunerState) -> float | None:
        """The delay to hold in the next identification (None: estimate it)."""
        return state.tau_hold_s if self.hold_tau else None

    def __post_init__(self) -> None:
        n, m = len(self.gain_names), len(self.metric_names)
        if not self.perturbation_floor:
            object.__setattr__(self, "perturbation_floor", (0.0,) * n)
        if not self.perturbation_max:
            object.__setattr__(self, "perturbation_max", tuple(self.max_step))
        per_gain = ("lower", "upper", "max_step", "perturbation_floor", "perturbation_max")
        per_metric = ("targets", "thresholds")
        for name, size in [(f, n) for f in per_gain] + [(f, m) for f in per_metric]:
            if len(getattr(self, name)) != size:
                raise ScenarioError(f"TunerConfig.{name} needs {size} values, got "
                                    f"{len(getattr(self, name))}")
        if n == 0 or m == 0:
            raise ScenarioError("need at least one gain and one metric")
        if self.feedback is not None and len(self.feedback) != n:
            raise ScenarioError(f"feedback needs one term per gain ({n}), got {len(self.feedback)}")
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ScenarioError(f"gain bounds need lower < upper: {self.lower} / {self.upper}")
        if self.differences not in ("backward", "central"):
            raise ScenarioError(f"differences {self.differences!r}; valid: backward, central")
        if self.sensitivity_update not in ("perturb", "broyden", "reuse"):
            raise ScenarioError(f"sensitivity_update {self.sensitivity_update!r}; valid: "
                                "perturb, broyden, reuse")
        if self.stop not in ("threshold", "statistical"):
            raise ScenarioError(f"stop rule {self.stop!r}; valid: threshold, statistical")
        if self.first_update not in ("pole_placement", "none"):
            raise ScenarioError(f"first_update {self.first_update!r}; valid: pole_placement, none")
        self._check_model_based()

    def _check_model_based(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ScenarioError(f"strategy {self.strategy!r}; valid: {', '.join(STRATEGIES)}")
        positive = {"band_sigma": self.band_sigma, "probe_scale": self.probe_scale,
                    "lm_damping": self.lm_damping, "locality": self.locality,
                    "trust_radius": self.trust_radius}
        for name, value in positive.items():
            if not (value > 0.0 and (math.isfinite(value) or name == "locality")):
                raise ScenarioError(f"TunerConfig.{name} must be finite and > 0, got {value!r}")
        if not self.scale_prior_dof >= 0.0:
            raise ScenarioError(f"TunerConfig.scale_prior_dof must be >= 0 (inf allowed), got "
                                f"{self.scale_prior_dof!r}")


@dataclass(frozen=True)
class Sensitivity:
    """A finite-difference sensitivity matrix d gamma / d k.

    Attributes
    ----------
    matrix : (m, n) [metric units per gain unit].
    gains : (n,) gains it was measured around.
    deltas : (n,) perturbation used per gain (signed; central: the forward one).
    method : ``"backward"``, ``"central"`` or ``"predicted"``.
    """

    matrix: FloatArray
    gains: tuple[float, ...]
    deltas: tuple[float, ...]
    method: str


@dataclass(frozen=True)
class GainProposal:
    """A gain update and where it came from.

    Attributes
    ----------
    gains_from, gains_to : gains before and after the update.
    method : ``"gauss_newton"`` or ``"pole_placement"``.
    raw_step : unlimited step (Gauss-Newton M^-1 g, or placement - gains_from).
    step_scale : factor (<= 1) applied by the step limit.
    clipped : True when the bounds changed the result.
    cost : J(k) at gains_from (Eq. 8) (NaN for placement).
    nu : gamma_d - gamma at gains_from.
    gain_cov : (n, n) cov(k) = M^-1 (NaN for placement).
    sensitivity : the S used (None for placement).
    """

    gains_from: tuple[float, ...]
    gains_to: tuple[float, ...]
    method: str
    raw_step: tuple[float, ...]
    step_scale: float
    clipped: bool
    cost: float
    nu: tuple[float, ...]
    gain_cov: FloatArray
    sensitivity: Sensitivity | None = None

    @property
    def gain_sigma(self) -> FloatArray:
        """(n,) standard deviations of the gains from cov(k)."""
        return np.sqrt(np.clip(np.diag(self.gain_cov), 0.0, None))


@dataclass(frozen=True)
class ManeuverPlan:
    """The next maneuver to fly.

    Attributes
    ----------
    index : 0-based maneuver number in the session.
    role : ``baseline``, ``perturbation`` or ``update``.
    gains : gains to write before the maneuver.
    reference : gains of the baseline this maneuver relates to (step limits are from here).
    tau_s : delay to hold in the identification (None: estimate it).
    perturbed : index of the perturbed gain (perturbations only).
    delta : signed perturbation of that gain.
    note : human-readable purpose.
    proposal : the update that produced these gains (updates only).
    """

    index: int
    role: Role
    gains: tuple[float, ...]
    reference: tuple[float, ...]
    tau_s: float | None = None
    perturbed: int | None = None
    delta: float = 0.0
    note: str = ""
    proposal: GainProposal | None = None


@dataclass(frozen=True)
class ManeuverRecord:
    """One completed maneuver: the plan flown and what was identified."""

    plan: ManeuverPlan
    observation: Observation


@dataclass(frozen=True)
class TunerState:
    """Everything the strategy knows: the start gains and the completed maneuvers."""

    start_gains: tuple[float, ...]
    history: tuple[ManeuverRecord, ...] = field(default=())

    @property
    def tau_hold_s(self) -> float | None:
        """The delay estimated on maneuver 1 (None before it)."""
        return self.history[0].observation.tau_s if self.history else None


@dataclass(frozen=True)
class Stop:
    """The end of the procedure.

    Attributes
    ----------
    reason : ``converged`` (threshold rule), ``statistical``, ``budget`` or
        ``placement_failed``.
    converged : True when the stop rule was met.
    gains : the final gains (those of the last baseline/update).
    metrics : the (pooled) estimate at those gains.
    gain_cov : cov(k) = M^-1 of the last Gauss-Newton step (None if none was taken).
    message : human-readable explanation.
    probability_inside : P(true metrics within the thresholds) under the final estimate
        (``model_based`` only; None otherwise).
    """

    reason: StopReason
    converged: bool
    gains: tuple[float, ...]
    metrics: MetricEstimate | None
    gain_cov: FloatArray | None
    message: str
    probability_inside: float | None = None


Decision = ManeuverPlan | Stop


def record(state: TunerState, plan: ManeuverPlan, observation: Observation) -> TunerState:
    """Append a completed maneuver (pure)."""
    if plan.index != len(state.history):
        raise ValueError(f"maneuver {plan.index} recorded as number {len(state.history)}")
    return TunerState(state.start_gains, state.history + (ManeuverRecord(plan, observation),))


def decide(config: TunerConfig, state: TunerState) -> Decision:
    """The next maneuver or the stop, from the history alone (see module doc)."""
    if config.strategy == "model_based":
        from groundtune.core.joint import decide_model_based

        return decide_model_based(config, state)
    if not state.history:
        k0 = tuple(float(k) for k in state.start_gains)
        return ManeuverPlan(0, "baseline", k0, k0, None, note="maneuver 1 at the start gains")
    last = state.history[-1]
    if last.plan.role != "perturbation":
        return _after_baseline(config, state)
    if len(state.history) >= config.max_maneuvers:
        base_gains = state.history[_baseline_index(state)].plan.gains
        return _stop(config, state, "budget", False, _pooled_at(config, state, base_gains),
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    return _after_perturbation(config, state)


def within_threshold(config: TunerConfig, est: MetricEstimate) -> bool:
    """Every metric within its relative threshold of the target (point estimate)."""
    err = np.abs(est.values - np.asarray(config.targets))
    return bool(np.all(err <= np.asarray(config.thresholds) * np.abs(config.targets)))


def band_within_threshold(config: TunerConfig, est: MetricEstimate) -> bool:
    """The +-2 sigma band of every metric inside its threshold band around the target."""
    err = np.abs(est.values - np.asarray(config.targets)) + 2.0 * est.sigma
    return bool(np.all(err <= np.asarray(config.thresholds) * np.abs(config.targets)))


def pooled_estimate(estimates: Sequence[MetricEstimate]) -> MetricEstimate:
    """Inverse-covariance weighted mean of independent estimates of the same metrics."""
    infos = [np.linalg.pinv(e.cov) for e in estimates]
    info = np.sum(infos, axis=0)
    cov = np.linalg.pinv(info)
    mean = cov @ np.sum([i @ e.values for i, e in zip(infos, estimates, strict=True)], axis=0)
    return MetricEstimate(estimates[0].names, mean, cov)


def finite_difference_sensitivity(
    base: FloatArray, perturbed: Sequence[tuple[int, float, FloatArray]], n_gains: int,
    method: Literal["backward", "central"], gains: Sequence[float],
) -> Sensitivity:
    """S from (gain index, signed delta, gamma) triples around ``base`` gamma.

    Backward: column i = (gamma_i - gamma_base) / delta_i. Central: the two maneuvers of gain i
    (deltas of opposite sign) give (gamma_+ - gamma_-) / (delta_+ - delta_-).
    """
    sens = np.full((base.size, n_gains), np.nan)
    deltas = [0.0] * n_gains
    for i in range(n_gains):
        rows = [(d, g) for j, d, g in perturbed if j == i]
        if method == "central" and len(rows) == 2:
            (d1, g1), (d2, g2) = rows
            sens[:, i] = (g1 - g2) / (d1 - d2)
        elif rows:
            d, g = rows[-1]
            sens[:, i] = (g - base) / d
        deltas[i] = rows[0][0] if rows else 0.0
    return Sensitivity(sens, tuple(gains), tuple(deltas), method)


def gauss_newton(
    config: TunerConfig, gains: Sequence[float], est: MetricEstimate, sens: Sensitivity
) -> GainProposal:
    """One limited Gauss-Newton step on J(k) = 1/2 nu' R^-1 nu + 1/2 ln|R| (Eq. 8-12).

    Raises
    ------
    IdentificationError
        If the sensitivity matrix contains NaN or R is not positive definite.
    """
    s = sens.matrix
    if not np.all(np.isfinite(s)):
        raise IdentificationError(f"sensitivity matrix not finite: {s.tolist()}")
    r_inv = np.linalg.pinv(est.cov)
    sign, logdet = np.linalg.slogdet(est.cov)
    if sign <= 0:
        raise IdentificationError(f"metric covariance R is not positive definite: {est.cov}")
    nu = np.asarray(config.targets) - est.values
    info = s.T @ r_inv @ s
    grad = s.T @ r_inv @ nu
    gain_cov: FloatArray = np.asarray(np.linalg.pinv(info), dtype=np.float64)
    raw = gain_cov @ grad
    cost = 0.5 * float(nu @ r_inv @ nu) + 0.5 * float(logdet)
    return limited_proposal(config, gains, raw, "gauss_newton", cost, nu, gain_cov, sens)


# --- private helpers ------------------------------------------------------------------------


def limited_proposal(
    config: TunerConfig, gains: Sequence[float], raw: FloatArray, method: str, cost: float,
    nu: FloatArray, gain_cov: FloatArray, sens: Sensitivity | None,
) -> GainProposal:
    """The proposal ``gains + raw``, scaled down to max_step and clipped into the bounds."""
    k = np.asarray(gains, dtype=np.float64)
    ratios = np.abs(raw) / np.asarray(config.max_step)
    scale = 1.0 / float(np.max(ratios)) if np.max(ratios) > 1.0 else 1.0
    target = k + scale * raw
    new = np.clip(target, config.lower, config.upper)
    return GainProposal(
        tuple(float(x) for x in k), tuple(float(x) for x in new), method,
        tuple(float(x) for x in raw), scale, bool(np.any(new != target)), cost,
        tuple(float(x) for x in nu), gain_cov, sens,
    )


def _baseline_index(state: TunerState) -> int:
    for i in range(len(state.history) - 1, -1, -1):
        if state.history[i].plan.role != "perturbation":
            return i
    raise ValueError("no baseline maneuver in the history")


def _tau(config: TunerConfig, state: TunerState) -> float | None:
    return state.tau_hold_s if config.hold_tau else None


def _metrics(config: TunerConfig, rec: ManeuverRecord) -> MetricEstimate:
    return rec.observation.metrics.select(config.metric_names)


def _pooled_at(config: TunerConfig, state: TunerState, gains: tuple[float, ...]) -> MetricEstimate:
    same = [_metrics(config, r) for r in state.history
            if r.plan.role != "perturbation" and r.plan.gains == gains]
    return same[0] if len(same) == 1 else pooled_estimate(same)


def _at_current_gains(config: TunerConfig, state: TunerState) -> MetricEstimate:
    return _pooled_at(config, state, state.history[-1].plan.gains)


def _perturbed(rec: ManeuverRecord) -> int:
    if rec.plan.perturbed is None:
        raise ValueError(f"maneuver {rec.plan.index} is a perturbation without a gain index")
    return rec.plan.perturbed


def _last_gain_cov(state: TunerState) -> FloatArray | None:
    for rec in reversed(state.history):
        p = rec.plan.proposal
        if p is not None and p.method == "gauss_newton":
            return p.gain_cov
    return None


def _stop(config: TunerConfig, state: TunerState, reason: StopReason, ok: bool,
          est: MetricEstimate | None, msg: str) -> Stop:
    gains = state.history[_baseline_index(state)].plan.gains
    return Stop(reason, ok, gains, est, _last_gain_cov(state), msg)


def _after_baseline(config: TunerConfig, state: TunerState) -> Decision:
    est = _at_current_gains(config, state)
    n_flown = len(state.history)
    if config.stop == "threshold" and within_threshold(config, est):
        return _stop(config, state, "converged", True, est,
                     f"every metric within its threshold after {n_flown} maneuvers")
    if config.stop == "statistical" and band_within_threshold(config, est):
        return _stop(config, state, "statistical", True, est,
                     f"the +-2 sigma band is inside the threshold after {n_flown} maneuvers")
    if n_flown >= config.max_maneuvers:
        return _stop(config, state, "budget", False, est,
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    last = state.history[-1].plan
    if config.stop == "statistical" and within_threshold(config, est):
        return ManeuverPlan(n_flown, "baseline", last.gains, last.gains, _tau(config, state),
                            note="repeat at the same gains to pool the estimate")
    if n_flown == 1 and config.first_update == "pole_placement":
        return placement_plan(config, state)
    if config.sensitivity_update != "perturb":
        plan = _broyden_plan(config, state, est)
        if plan is not None:
            return plan
    return _perturbation_plan(config, state, _baseline_index(state), 0, -1.0)


def broyden_update(sens: FloatArray, dk: FloatArray, dgamma: FloatArray) -> FloatArray:
    """Rank-one (Broyden) correction of S so that S_new dk = dgamma."""
    return np.asarray(sens + np.outer(dgamma - sens @ dk, dk) / float(dk @ dk), dtype=np.float64)


def _broyden_plan(config: TunerConfig, state: TunerState, est: MetricEstimate
                  ) -> ManeuverPlan | None:
    last = state.history[-1].plan
    prop = last.proposal
    if last.role != "update" or prop is None or prop.sensitivity is None:
        return None
    before = _pooled_at(config, state, prop.gains_from)
    dk = np.asarray(last.gains) - np.asarray(prop.gains_from)
    targets = np.asarray(config.targets)
    w = np.linalg.pinv(before.cov)
    nu_old, nu_new = targets - before.values, targets - est.values
    if not np.any(dk) or float(nu_new @ w @ nu_new) >= float(nu_old @ w @ nu_old):
        return None  # no step, or the error grew: measure the sensitivity again
    matrix = prop.sensitivity.matrix
    if config.sensitivity_update == "broyden":
        matrix = broyden_update(matrix, dk, est.values - before.values)
    how = config.sensitivity_update
    sens = Sensitivity(matrix, last.gains, tuple(float(x) for x in dk), how)
    new = gauss_newton(config, last.gains, est, sens)
    return ManeuverPlan(len(state.history), "update", new.gains_to, last.gains,
                        _tau(config, state), note=f"Gauss-Newton update ({how} sensitivity)",
                        proposal=new)


def placement_plan(config: TunerConfig, state: TunerState) -> Decision:
    """The first update by pole placement on the maneuver-1 model (limited by max_step).

    Falls back to the first perturbation when there is no model or feedback structure; a
    ``placement_failed`` stop when the placement has no solution.
    """
    rec = state.history[0]
    try:
        prop = placement_proposal(config, rec)
    except IdentificationError as err:
        return _stop(config, state, "placement_failed", False, _metrics(config, rec), str(err))
    if prop is None:
        return _perturbation_plan(config, state, 0, 0, -1.0)
    return ManeuverPlan(1, "update", prop.gains_to, rec.plan.gains, _tau(config, state),
                        note="first update by pole placement on the identified model",
                        proposal=prop)


def placement_proposal(config: TunerConfig, rec: ManeuverRecord) -> GainProposal | None:
    """Pole placement on the model identified in ``rec``, limited by max_step and the bounds.

    None when there is no model, no feedback structure, or no zeta / omega_n target.

    Raises
    ------
    IdentificationError
        If the placement has no solution.
    """
    model = rec.observation.model
    goal = dict(zip(config.metric_names, config.targets, strict=True))
    omega = next((goal[n] for n in ("omega_n_rad_s", "omega_n") if n in goal), None)
    if model is None or config.feedback is None or "zeta" not in goal or omega is None:
        return None
    placed = place_gains(model, config.feedback, rec.plan.gains, goal["zeta"], omega)
    k0 = np.asarray(rec.plan.gains)
    nu = np.asarray(config.targets) - _metrics(config, rec).values
    nan_cov: FloatArray = np.full((k0.size, k0.size), np.nan)
    return limited_proposal(config, rec.plan.gains, placed - k0, "pole_placement", math.nan, nu,
                            nan_cov, None)


def _perturbation_plan(config: TunerConfig, state: TunerState, base: int, gain: int,
                       direction: float) -> ManeuverPlan:
    rec = state.history[base]
    k = np.asarray(rec.plan.gains, dtype=np.float64)
    size = _perturbation_size(config, state, base, gain)
    toward_zero = -math.copysign(1.0, k[gain]) if k[gain] != 0.0 else -1.0
    delta = size * toward_zero if direction < 0 else -size * toward_zero
    if not config.lower[gain] <= k[gain] + delta <= config.upper[gain]:
        delta = -delta
    new = k.copy()
    new[gain] += delta
    name = config.gain_names[gain]
    return ManeuverPlan(
        len(state.history), "perturbation", tuple(float(x) for x in new), rec.plan.gains,
        _tau(config, state), perturbed=gain, delta=float(delta),
        note=f"perturb {name} by {delta:+.4g} ({'forward' if direction > 0 else 'backward'})",
    )


def _perturbation_size(config: TunerConfig, state: TunerState, base: int, gain: int) -> float:
    rec = state.history[base]
    k = rec.plan.gains[gain]
    size = max(config.perturbation_rel * abs(k), config.perturbation_floor[gain])
    column = _known_sensitivity_column(config, state, base, gain)
    if column is not None:
        r_inv = np.linalg.pinv(_metrics(config, rec).cov)
        snr_per_unit = math.sqrt(max(float(column @ r_inv @ column), 0.0)) / math.sqrt(2.0)
        if snr_per_unit > 0.0:
            size = max(size, config.floor_sigma / snr_per_unit)
    return min(size, config.perturbation_max[gain], config.max_step[gain])


def _known_sensitivity_column(config: TunerConfig, state: TunerState, base: int,
                              gain: int) -> FloatArray | None:
    for rec in reversed(state.history[: base + 1]):
        p = rec.plan.proposal
        if p is not None and p.sensitivity is not None:
            col = p.sensitivity.matrix[:, gain]
            if np.all(np.isfinite(col)):
                return np.asarray(col)
    model = state.history[base].observation.model
    if model is None or config.feedback is None:
        return None
    col = predicted_sensitivity(model, config.feedback, state.history[base].plan.gains,
                                config.metric_names)[:, gain]
    return np.asarray(col) if np.all(np.isfinite(col)) else None


def _after_perturbation(config: TunerConfig, state: TunerState) -> Decision:
    base = _baseline_index(state)
    done = state.history[base + 1:]
    per_gain = 2 if config.differences == "central" else 1
    n_gains = len(config.gain_names)
    if len(done) < per_gain * n_gains:
        gain, side = divmod(len(done), per_gain)
        direction = -1.0 if side == 0 else 1.0
        return _perturbation_plan(config, state, base, gain, direction)
    base_rec = state.history[base]
    est = _pooled_at(config, state, base_rec.plan.gains)
    triples = [(_perturbed(r), r.plan.delta, _metrics(config, r).values) for r in done]
    sens = finite_difference_sensitivity(est.values, triples, n_gains, config.differences,
                                         base_rec.plan.gains)
    prop = gauss_newton(config, base_rec.plan.gains, est, sens)
    return ManeuverPlan(len(state.history), "update", prop.gains_to, base_rec.plan.gains,
                        _tau(config, state), note="Gauss-Newton update", proposal=prop)
