"""The ``paper`` and ``statistical`` strategies: one-at-a-time perturbations, Gauss-Newton.

Theory of operation
-------------------
``decide(config, state)`` computes the next maneuver (its gains, role and the delay to hold in
the identification) or the end of the session from the history alone, so every decision is
reproducible from the record of observations (journal resume and replay).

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
   threshold of the target (``paper``, :class:`PaperConfig`), or when the +-``band_sigma``
   band of the estimate pooled over the maneuvers flown at the current gains lies inside the
   threshold (``statistical``, :class:`StatisticalConfig`; while the point estimate is already
   inside but the band is not, the same gains are flown again to pool); stop after
   ``max_maneuvers`` in any case.

The perturbation floor: a finite difference over dk_i of two estimates with covariance R has
a signal-to-noise ratio ||R^-1/2 S_i|| |dk_i| / sqrt(2). The floor makes it at least
``floor_sigma``, using the best sensitivity known at the time (the last measured one, else
the one predicted by the identified model when the scenario declares the feedback structure),
and never less than the scenario's absolute floor.
"""


from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from groundtune.core.placement import predicted_sensitivity
from groundtune.core.strategies.configs import PaperConfig
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_steps import (
    band_within_threshold,
    baseline_index,
    broyden_update,
    finite_difference_sensitivity,
    first_plan,
    gauss_newton,
    last_gain_cov,
    metrics_of,
    placement_proposal,
    placement_update_plan,
    pooled_at,
    within_threshold,
)
from groundtune.core.tuner_types import (
    Decision,
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Sensitivity,
    Stop,
    StopReason,
    TunerState,
)
from groundtune.errors import IdentificationError, ScenarioError

__all__ = ["decide_paper", "placement_plan"]

FloatArray = NDArray[np.float64]


def decide_paper(config: TunerConfig, state: TunerState) -> Decision:
    """The next maneuver or the stop, from the history alone (see module doc)."""
    if not state.history:
        return first_plan(state)
    last = state.history[-1]
    if last.plan.role != "perturbation":
        return _after_baseline(config, state)
    if len(state.history) >= config.max_maneuvers:
        base_gains = state.history[baseline_index(state)].plan.gains
        return _stop(state, "budget", False, pooled_at(config, state, base_gains),
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    return _after_perturbation(config, state)


def _settings(config: TunerConfig) -> PaperConfig:
    if not isinstance(config.strategy, PaperConfig):
        raise ScenarioError(f"the paper strategy needs a PaperConfig, got {config.strategy!r}")
    return config.strategy


def _perturbed(rec: ManeuverRecord) -> int:
    if rec.plan.perturbed is None:
        raise ValueError(f"maneuver {rec.plan.index} is a perturbation without a gain index")
    return rec.plan.perturbed


def _stop(state: TunerState, reason: StopReason, ok: bool, est: MetricEstimate | None,
          msg: str) -> Stop:
    gains = state.history[baseline_index(state)].plan.gains
    return Stop(reason, ok, gains, est, last_gain_cov(state), msg)


def _after_baseline(config: TunerConfig, state: TunerState) -> Decision:
    est = pooled_at(config, state, state.history[-1].plan.gains)
    n_flown = len(state.history)
    band = _settings(config).stop_band_sigma
    if band is None and within_threshold(config, est):
        return _stop(state, "converged", True, est,
                     f"every metric within its threshold after {n_flown} maneuvers")
    if band is not None and band_within_threshold(config, est, band):
        return _stop(state, "statistical", True, est,
                     f"the +-{band:g} sigma band is inside the threshold after {n_flown} "
                     "maneuvers")
    if n_flown >= config.max_maneuvers:
        return _stop(state, "budget", False, est,
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    last = state.history[-1].plan
    if band is not None and within_threshold(config, est):
        return ManeuverPlan(n_flown, "baseline", last.gains, last.gains, config.tau_hold(state),
                            note="repeat at the same gains to pool the estimate")
    if n_flown == 1 and config.first_update == "pole_placement":
        return placement_plan(config, state)
    if _settings(config).sensitivity_update != "perturb":
        plan = _broyden_plan(config, state, est)
        if plan is not None:
            return plan
    return _perturbation_plan(config, state, baseline_index(state), 0, -1.0)


def _broyden_plan(config: TunerConfig, state: TunerState, est: MetricEstimate
                  ) -> ManeuverPlan | None:
    last = state.history[-1].plan
    prop = last.proposal
    if last.role != "update" or prop is None or prop.sensitivity is None:
        return None
    before = pooled_at(config, state, prop.gains_from)
    dk = np.asarray(last.gains) - np.asarray(prop.gains_from)
    targets = np.asarray(config.targets)
    w = np.linalg.pinv(before.cov)
    nu_old, nu_new = targets - before.values, targets - est.values
    if not np.any(dk) or float(nu_new @ w @ nu_new) >= float(nu_old @ w @ nu_old):
        return None  # no step, or the error grew: measure the sensitivity again
    matrix = prop.sensitivity.matrix
    if _settings(config).sensitivity_update == "broyden":
        matrix = broyden_update(matrix, dk, est.values - before.values)
    how = _settings(config).sensitivity_update
    sens = Sensitivity(matrix, last.gains, tuple(float(x) for x in dk), how)
    new = gauss_newton(config, last.gains, est, sens)
    return ManeuverPlan(len(state.history), "update", new.gains_to, last.gains,
                        config.tau_hold(state), note=f"Gauss-Newton update ({how} sensitivity)",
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
        return _stop(state, "placement_failed", False, metrics_of(config, rec), str(err))
    if prop is None:
        return _perturbation_plan(config, state, 0, 0, -1.0)
    return placement_update_plan(config, state, prop)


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
        config.tau_hold(state), perturbed=gain, delta=float(delta),
        note=f"perturb {name} by {delta:+.4g} ({'forward' if direction > 0 else 'backward'})",
    )


def _perturbation_size(config: TunerConfig, state: TunerState, base: int, gain: int) -> float:
    rec = state.history[base]
    k = rec.plan.gains[gain]
    size = max(_settings(config).perturbation_rel * abs(k), config.perturbation_floor[gain])
    column = _known_sensitivity_column(config, state, base, gain)
    if column is not None:
        r_inv = np.linalg.pinv(metrics_of(config, rec).cov)
        snr_per_unit = math.sqrt(max(float(column @ r_inv @ column), 0.0)) / math.sqrt(2.0)
        if snr_per_unit > 0.0:
            size = max(size, _settings(config).floor_sigma / snr_per_unit)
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
    base = baseline_index(state)
    done = state.history[base + 1:]
    per_gain = 2 if _settings(config).differences == "central" else 1
    n_gains = len(config.gain_names)
    if len(done) < per_gain * n_gains:
        gain, side = divmod(len(done), per_gain)
        direction = -1.0 if side == 0 else 1.0
        return _perturbation_plan(config, state, base, gain, direction)
    base_rec = state.history[base]
    est = pooled_at(config, state, base_rec.plan.gains)
    triples = [(_perturbed(r), r.plan.delta, metrics_of(config, r).values) for r in done]
    sens = finite_difference_sensitivity(est.values, triples, n_gains,
                                         _settings(config).differences,
                                         base_rec.plan.gains)
    prop = gauss_newton(config, base_rec.plan.gains, est, sens)
    return ManeuverPlan(len(state.history), "update", prop.gains_to, base_rec.plan.gains,
                        config.tau_hold(state), note="Gauss-Newton update", proposal=prop)
