"""The ``model_based`` strategy: fly to fit one gain-parameterised LOES to all maneuvers.

Theory of operation
-------------------
The joint model and its metrics are :mod:`groundtune.core.joint`.

**Experiment design.** Maneuver 1 at the start gains; the first update by pole placement on
the maneuver-1 model (as the paper) when the scenario declares the feedback structure. Until
the joint model is identifiable, the next maneuver is pole placement on the *latest*
maneuver's model (limited by max_step), made to leave the affine span of the gains flown by
at least as much as the probe below would: a step too nearly along the gains flown has its
part across them lengthened to the probe's and its part along them shortened to stay within
max_step. It both approaches the target and supplies the missing direction (on the paper case
it lands maneuver 3 near the target). Without a feedback structure or a model it perturbs all
gains at once from the
latest gains along the direction (in gains scaled by max_step) orthogonal to the gain
differences already flown: the direction the joint information matrix lacks. For an affine
model the information along it grows with the square of the step, so the step is as large
as the scenario allows for a perturbation: ``probe_scale`` max_step (scaled length), each
gain at most its ``perturbation_max``, inside the bounds; of the two signs, the one toward
the unlimited target of the last proposal (the placement's), else the one inside the bounds.

**Step.** Levenberg-Marquardt on the joint model, J(k) = 1/2 nu' W nu, nu = gamma_d - gamma(k),
W = diag(1 / (threshold * gamma_d)^2) (errors in units of the tolerance), iterated on the
model to its minimum (the model is cheap), then limited to ``max_step`` from the latest
gains and clipped into the bounds.

**Stop.** At the gains of the latest maneuver (which was flown at the gains proposed by the
previous decision, so it confirms them) the joint model's +-``band_sigma`` band of every
metric (its sigma floored by ``band_floor`` of the target when set) lies inside its
threshold, the latest maneuver's own estimate is inside the threshold
(the flown point measured, not only the model's band), and the data there are worth at least
``min_support`` maneuvers (sum of 1 / f_i, the joint fit's locality weights: with 2 a single
maneuver's estimate never stops the session alone, a second one near it confirms): stop,
report those gains, gamma(k) with its covariance and the probability that the true metrics
are inside (Gaussian, deterministic quadrature).
Otherwise fly the next Levenberg-Marquardt gains; the budget ends it in any case.

**Structural mode.** With ``structural_width`` > 0 the decisions from maneuver 2 on are
:mod:`groundtune.core.structural_mode`'s (stop on the estimate pooled through the loop's
structure, fly placements on the latest model); the joint design above decides only where that
mode does not apply.

Every decision is a pure function of the history (journal resume and replay).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.joint import (
    JointModel,
    JointPrediction,
    fit_joint,
    gain_design_rank,
    levenberg_marquardt,
    locality_factors,
    predict,
    probability_inside,
)
from groundtune.core.joint_serial import with_serial_scales
from groundtune.core.joint_weights import pooled_covariances, with_metric_scales
from groundtune.core.strategies.configs import ModelBasedConfig
from groundtune.core.structural_mode import structural_decision
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_steps import (
    band_within_threshold,
    first_plan,
    metrics_of,
    placement_proposal,
    placement_update_plan,
    within_threshold,
)
from groundtune.core.tuner_types import (
    Decision,
    GainProposal,
    ManeuverPlan,
    Sensitivity,
    Stop,
    TunerState,
)
from groundtune.errors import IdentificationError, ScenarioError

__all__ = ["decide_model_based", "joint_model_of"]

FloatArray = NDArray[np.float64]

_EXTRAPOLATION = 4.0  # largest growth of the predicted metric sigma over one step


def decide_model_based(config: TunerConfig, state: TunerState) -> Decision:
    """The next maneuver or the stop of the ``model_based`` strategy (module doc)."""
    hist = state.history
    mb = _settings(config)
    if not hist:
        return first_plan(state)
    if len(hist) == 1 and config.first_update == "pole_placement" and config.feedback:
        first = _first_placement(config, state)
        if first is not None:
            return first
    if mb.structural_width > 0.0 and len(hist) >= 2:
        structural = structural_decision(config, state, mb.structural_width,
                                         mb.structural_min_support, mb.band_sigma,
                                         mb.placement_delay != "none", mb.scale_prior_dof,
                                         mb.band_floor, mb.structural_prediction)
        if structural is not None:
            return structural
    flown = [r.plan.gains for r in hist]
    if gain_design_rank(flown) < len(config.gain_names):
        if len(hist) >= config.max_maneuvers:
            return _stop(config, state, None, "budget", "joint model never identifiable")
        probe = _probe_plan(config, state)
        return _approach_plan(config, state, probe) or probe
    model = joint_model_of(config, state)
    latest = hist[-1].plan.gains
    pred = predict(model, latest, config, mb.metric_set)
    if (band_within_threshold(config, pred.metrics, mb.band_sigma, mb.band_floor)
            and _confirmed(config, state)):
        return _stop(config, state, model, "statistical",
                     f"the joint model's +-{mb.band_sigma:g} sigma band at the flown gains "
                     f"is inside the threshold, the maneuver flown there measures inside it "
                     f"and {_support(config, state):.2g} maneuvers support it, after "
                     f"{len(hist)} maneuvers")
    if len(hist) >= config.max_maneuvers:
        return _stop(config, state, model, "budget",
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    return _update_plan(config, state, model, pred)


def _support(config: TunerConfig, state: TunerState) -> float:
    """Maneuvers' worth of data at the latest gains: sum_i 1 / f_i of the joint fit's
    locality factors (a maneuver flown there counts 1, one a ``locality`` away 1/2)."""
    flown = [r.plan.gains for r in state.history]
    factors = locality_factors(flown, flown[-1], config.max_step, _settings(config).locality)
    return float(np.sum(1.0 / factors))


def _confirmed(config: TunerConfig, state: TunerState) -> bool:
    """The flown point itself, not only the model's band: the latest maneuver's own estimate
    inside the threshold, and at least ``min_support`` maneuvers' worth of data there."""
    own = within_threshold(config, metrics_of(config, state.history[-1]))
    return own and _support(config, state) >= _settings(config).min_support - 1e-9


def _settings(config: TunerConfig) -> ModelBasedConfig:
    if not isinstance(config.strategy, ModelBasedConfig):
        raise ScenarioError(
            f"the model_based strategy needs a ModelBasedConfig, got {config.strategy!r}")
    return config.strategy


def _first_placement(config: TunerConfig, state: TunerState) -> Decision | None:
    """Pole placement on the maneuver-1 model (as the paper); a ``placement_failed`` stop
    when it has no solution and the budget is spent; None to go on with the joint design."""
    rec = state.history[0]
    try:
        prop = placement_proposal(config, rec, _settings(config).placement_delay == "all")
    except IdentificationError as err:
        if len(state.history) < config.max_maneuvers:
            return None
        return Stop("placement_failed", False, rec.plan.gains, metrics_of(config, rec), None,
                    str(err))
    return None if prop is None else placement_update_plan(config, state, prop)


def joint_model_of(config: TunerConfig, state: TunerState) -> JointModel:
    """The joint model of every maneuver in the history, expanded around the latest gains
    (each weighted by its own covariance or, ``joint_weights = "pooled"``, by the pooled one;
    with ``joint_scale = "metrics"`` a variance factor per metric; with ``joint_serial = "hac"``
    each metric's widened for correlated consecutive maneuvers).

    Raises
    ------
    IdentificationError
        If a maneuver has no theta / cov(theta) or the model is not identifiable.
    """
    gains, thetas, covs = [], [], []
    for rec in state.history:
        obs = rec.observation
        if obs.theta is None or obs.theta_cov is None:
            raise IdentificationError(
                f"maneuver {rec.plan.index + 1}: the model_based strategy needs theta and "
                "cov(theta) in the observation")
        gains.append(rec.plan.gains)
        thetas.append(np.asarray(obs.theta, dtype=np.float64))
        covs.append(np.asarray(obs.theta_cov, dtype=np.float64))
    latest = state.history[-1].plan.gains
    mb = _settings(config)
    factors = locality_factors(gains, latest, config.max_step, mb.locality)
    if mb.joint_weights == "pooled":
        covs = pooled_covariances(covs, factors)
    model = fit_joint(gains, thetas, covs, latest, mb.scale_prior_dof, factors)
    if mb.joint_scale == "metrics":
        model = with_metric_scales(model, gains, thetas, covs, factors, mb.metric_set,
                                   mb.scale_prior_dof)
    if mb.joint_serial == "hac":
        model = with_serial_scales(model, gains, thetas, covs, factors, mb.metric_set,
                                   mb.joint_serial_lags)
    return model


def _probe_direction(config: TunerConfig, flown: Sequence[Sequence[float]]) -> FloatArray:
    """Unit direction (in gains scaled by max_step) orthogonal to the gain differences flown."""
    k = np.asarray(flown, dtype=np.float64) / np.asarray(config.max_step, dtype=np.float64)
    n = k.shape[1]
    diffs = k[:-1] - k[-1] if k.shape[0] > 1 else np.zeros((1, n))
    _, sv, vt = np.linalg.svd(np.vstack([diffs, np.zeros((1, n))]))
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv[0]))))
    free = vt[min(rank, n - 1):]
    d = free[0] if free.shape[0] == 1 else np.sum(free, axis=0)
    return np.asarray(d / np.linalg.norm(d), dtype=np.float64)


def _probe_plan(config: TunerConfig, state: TunerState) -> ManeuverPlan:
    flown = [r.plan.gains for r in state.history]
    last = np.asarray(flown[-1], dtype=np.float64)
    unit = np.asarray(config.max_step, dtype=np.float64)
    u = _probe_direction(config, flown)
    step = u * unit * _settings(config).probe_scale
    step *= min(1.0, float(np.min(np.asarray(config.perturbation_max)
                                  / np.maximum(np.abs(step), 1e-300))))
    toward = _remaining_target(config, state) - last
    if float(step @ (toward / unit**2)) < 0.0:
        step = -step
    if not np.all((last + step >= config.lower) & (last + step <= config.upper)):
        step = -step
    new = np.clip(last + step, config.lower, config.upper)
    delta = new - last
    i = int(np.argmax(np.abs(delta) / unit))
    return ManeuverPlan(
        len(state.history), "perturbation", tuple(float(x) for x in new), tuple(flown[-1]),
        config.tau_hold(state), perturbed=i, delta=float(delta[i]),
        note="simultaneous perturbation of all gains, orthogonal to the gains flown "
             f"({', '.join(f'{x:+.4g}' for x in delta)})")


def _split(config: TunerConfig, flown: Sequence[Sequence[float]],
           new: Sequence[float] | FloatArray) -> tuple[FloatArray, FloatArray]:
    """``new - flown[-1]`` in gains scaled by max_step, split into its parts inside and
    outside the affine span of the gain sets flown (the outside part is what ``new`` adds to
    the joint model's design)."""
    unit = np.asarray(config.max_step, dtype=np.float64)
    k = np.asarray(flown, dtype=np.float64) / unit
    step = np.asarray(new, dtype=np.float64) / unit - k[-1]
    diffs = k[:-1] - k[-1]
    if diffs.shape[0] == 0:
        return np.zeros_like(step), step
    _, sv, vt = np.linalg.svd(diffs)
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv[0]))))
    inside = vt[:rank].T @ (vt[:rank] @ step)
    return inside, step - inside


def _tilted(along: FloatArray, across: FloatArray, length: float) -> FloatArray:
    """A scaled step with ``across`` lengthened to ``length`` and ``along`` shortened until
    no gain moves more than one max_step (``across`` alone is kept if it must be)."""
    u = across / np.linalg.norm(across)
    across_full = length * u
    for c in np.linspace(1.0, 0.0, 21):
        step = c * along + across_full
        if float(np.max(np.abs(step))) <= 1.0 + 1e-12:
            return np.asarray(step, dtype=np.float64)
    return np.asarray(across_full / max(1.0, float(np.max(np.abs(across_full)))),
                      dtype=np.float64)


def _approach_plan(config: TunerConfig, state: TunerState,
                   probe: ManeuverPlan) -> ManeuverPlan | None:
    """Pole placement on the latest maneuver's model (limited by max_step), made to add at
    least as much to the joint model's design as the orthogonal ``probe`` would: when its step
    along the gains flown is too nearly collinear, its part across them is lengthened to the
    probe's (toward the placement's side) and its part along them shortened to stay within
    max_step. It then both approaches the target and makes the joint model identifiable.
    None when the scenario's first update is not pole placement, there is no feedback
    structure or model, or the placement has no solution."""
    if config.first_update != "pole_placement":
        return None
    rec = state.history[-1]
    try:
        prop = placement_proposal(config, rec, _settings(config).placement_delay != "none")
    except IdentificationError:
        return None
    if prop is None:
        return None
    k = np.asarray(rec.plan.gains, dtype=np.float64)
    flown = [r.plan.gains for r in state.history]
    need = float(np.linalg.norm(_split(config, flown, probe.gains)[1]))
    along, across = _split(config, flown, prop.gains_to)
    note = "pole placement on the latest model: toward the target and across the gains flown"
    if float(np.linalg.norm(across)) < need:
        if float(np.linalg.norm(across)) < 1e-9:
            across = _split(config, flown, probe.gains)[1]
        wanted = k + np.asarray(config.max_step, dtype=np.float64) * _tilted(along, across, need)
        tilted = np.clip(wanted, config.lower, config.upper)
        if float(np.linalg.norm(_split(config, flown, tilted)[1])) < 0.5 * need:
            return None
        prop = replace(prop, gains_to=tuple(float(x) for x in tilted),
                       clipped=bool(np.any(tilted != wanted)))
        note = ("pole placement on the latest model, tilted across the gains flown by the "
                "probe's length")
    return ManeuverPlan(len(state.history), "update", prop.gains_to, prop.gains_from,
                        config.tau_hold(state), proposal=prop, note=note)


def _remaining_target(config: TunerConfig, state: TunerState) -> FloatArray:
    """The unlimited target of the last proposal (the latest gains if none)."""
    plan = state.history[-1].plan
    last = np.asarray(plan.gains, dtype=np.float64)
    prop = plan.proposal
    if prop is None or not np.all(np.isfinite(prop.raw_step)):
        return last
    goal = np.asarray(prop.gains_from) + np.asarray(prop.raw_step)
    return np.asarray(np.clip(goal, config.lower, config.upper), dtype=np.float64)


def _update_plan(config: TunerConfig, state: TunerState, model: JointModel,
                 pred: JointPrediction) -> ManeuverPlan:
    mb = _settings(config)
    latest = np.asarray(state.history[-1].plan.gains, dtype=np.float64)
    best = levenberg_marquardt(model, config, mb.metric_set, latest, mb.lm_damping)
    raw = best - latest
    ratios = np.abs(raw) / np.asarray(config.max_step)
    reach = max(float(np.max(ratios)), float(np.linalg.norm(ratios)) / mb.trust_radius)
    scale = _supported_scale(config, model, pred, latest, raw,
                             1.0 / reach if reach > 1.0 else 1.0)
    target = latest + scale * raw
    new = np.clip(target, config.lower, config.upper)
    nu = np.asarray(config.targets) - pred.metrics.values
    tol = np.asarray(config.thresholds) * np.abs(config.targets)
    cost = 0.5 * float(np.sum((nu / tol) ** 2))
    gain_cov = _gain_cov(pred)
    sens = Sensitivity(pred.jacobian, tuple(float(x) for x in latest),
                       tuple(0.0 for _ in latest), "joint_model")
    prop = GainProposal(
        tuple(float(x) for x in latest), tuple(float(x) for x in new), "levenberg_marquardt",
        tuple(float(x) for x in raw), scale, bool(np.any(new != target)), cost,
        tuple(float(x) for x in nu), gain_cov, sens)
    return ManeuverPlan(len(state.history), "update", prop.gains_to, prop.gains_from,
                        config.tau_hold(state), note="Levenberg-Marquardt step on the joint model",
                        proposal=prop)


def _supported_scale(config: TunerConfig, model: JointModel, pred: JointPrediction,
                     latest: FloatArray, raw: FloatArray, scale: float) -> float:
    """Halve the step (at most 4 times) while the model extrapolates: the predicted sigma
    of a metric at the new gains above ``_EXTRAPOLATION`` times that at the latest gains
    (in threshold units, floored at half the threshold), or the metrics undefined there."""
    tol = np.asarray(config.thresholds) * np.abs(config.targets)
    allowed = _EXTRAPOLATION * np.maximum(pred.metrics.sigma / tol, 0.5)
    for _ in range(4):
        new = np.clip(latest + scale * raw, config.lower, config.upper)
        try:
            sigma = predict(model, new, config, _settings(config).metric_set).metrics.sigma / tol
        except IdentificationError:
            sigma = np.full(tol.shape, np.inf)
        if np.all(sigma <= allowed):
            break
        scale *= 0.5
    return scale


def _gain_cov(pred: JointPrediction) -> FloatArray:
    """cov(k) of the gains meeting the target: (S' R^-1 S)^-1 with the model's S and R."""
    s = pred.jacobian
    r_inv = np.linalg.pinv(pred.metrics.cov)
    return np.asarray(np.linalg.pinv(s.T @ r_inv @ s), dtype=np.float64)


def _stop(config: TunerConfig, state: TunerState, model: JointModel | None, reason: str,
          msg: str) -> Stop:
    gains = state.history[-1].plan.gains
    if model is None:
        est = state.history[-1].observation.metrics.select(config.metric_names)
        return Stop("budget", False, gains, est, None, msg)
    pred = predict(model, gains, config, _settings(config).metric_set)
    p_in = probability_inside(pred.metrics, config.targets, config.thresholds)
    ok = reason == "statistical"
    return Stop("statistical" if ok else "budget", ok, gains, pred.metrics, _gain_cov(pred),
                f"{msg}; P(true metrics inside) = {p_in:.3f}", probability_inside=p_in)
