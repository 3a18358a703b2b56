"""The ``model_based`` strategy's structural mode (``[strategy] structural_width``, issue 14).

Theory of operation
-------------------
With a feedback structure and a finite ``structural_width`` the strategy, from maneuver 2 on,

- **stops** when the estimate at the latest gains pooled through the structure
  (:mod:`groundtune.core.structural_pool`: every maneuver's estimate moved to the latest gains
  by the delayed loop's predicted change, that change taken to err by ``structural_width`` of
  itself) has its +-``band_sigma`` band (sigma floored by ``band_floor`` of the target, as
  the joint design's) inside the threshold, the latest maneuver's own estimate
  is inside the threshold, the pool is worth at least ``structural_min_support`` maneuvers
  there, and no moved estimate disagrees with the latest one (Mahalanobis distance squared
  above the 99 % point of chi2 with 2 dof); the pool's covariances carry the variance factor of
  its scatter (``scale_prior_dof``, as the joint fit's);
- otherwise **flies** the pole placement on the latest maneuver's model (with the identified
  delay in the loop when ``placement_delay`` is not ``"none"``), limited by max_step: near the
  target each placement lands close to it, so the maneuvers pile up where the pool needs them,
  instead of the joint model's spread across the gains;
- ends at the budget as any session.

It gives the decision back to the joint design (returns None) when the metrics are not
(zeta, omega_n), the model or delay is missing, or the placement has no solution.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.joint import probability_inside
from groundtune.core.measured_reclose import measured_changes
from groundtune.core.structural_pool import (
    StructuralPool,
    pool_structural,
    structural_changes,
    structural_jacobian,
)
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_steps import (
    band_within_threshold,
    metrics_of,
    placement_proposal,
    within_threshold,
)
from groundtune.core.tuner_types import (
    Decision,
    ManeuverPlan,
    ManeuverRecord,
    Stop,
    TunerState,
)
from groundtune.errors import IdentificationError

__all__ = ["structural_decision", "structural_pool_of", "CONSISTENCY_CHI2"]

FloatArray = NDArray[np.float64]

#: 99 % point of chi2 with 2 dof: a moved estimate farther than this from the latest's vetoes
#: the stop.
CONSISTENCY_CHI2 = 9.21

_METRIC_NAMES = (("zeta", "omega_n_rad_s"), ("zeta", "omega_n"))


def structural_pool_of(config: TunerConfig, state: TunerState, width: float,
                       scale_prior_dof: float = math.inf,
                       prediction: str = "poles") -> StructuralPool | None:
    """The structural pool at the latest gains (None when the mode does not apply).

    ``prediction``: ``"poles"`` or ``"measured"`` (the latest maneuver's measured response
    re-closed, :func:`groundtune.core.measured_reclose.measured_changes`; the poles' when the
    maneuver has none or its matches fail: the pool's ``prediction`` says which was used)."""
    hist = state.history
    rec = hist[-1]
    tau = rec.observation.tau_s if rec.observation.tau_s is not None else state.tau_hold_s
    model = rec.observation.model
    if (tuple(config.metric_names) not in _METRIC_NAMES or config.feedback is None
            or model is None or tau is None or len(hist) < 2):
        return None
    others = [r.plan.gains for r in hist[:-1]]
    try:
        changes = (_measured_changes(config, rec, others) if prediction == "measured"
                   else None)
        used = "poles" if changes is None else "measured"
        if changes is None:
            changes = structural_changes(model, config.feedback, rec.plan.gains, others, tau)
        pool = pool_structural(metrics_of(config, rec), [metrics_of(config, r) for r in hist[:-1]],
                               changes, width, rec.plan.gains, scale_prior_dof)
        return replace(pool, prediction=used) if used != "poles" else pool
    except (IdentificationError, np.linalg.LinAlgError):
        return None


def _measured_changes(config: TunerConfig, rec: ManeuverRecord,
                      others: list[tuple[float, ...]]) -> FloatArray | None:
    """The measured response's changes to the latest gains (None: no measured response,
    identified LOES or delay on the latest maneuver, or its matches fail)."""
    obs = rec.observation
    assert config.feedback is not None
    if (obs.response is None or obs.theta is None or np.size(obs.theta) != 6
            or obs.tau_s is None):
        return None
    start = np.concatenate((np.asarray(obs.theta, dtype=np.float64), [obs.tau_s]))
    try:
        return measured_changes(obs.response, config.feedback, rec.plan.gains, others, start)
    except (IdentificationError, np.linalg.LinAlgError):
        return None


def structural_decision(config: TunerConfig, state: TunerState, width: float,
                        min_support: float, band_sigma: float, with_delay: bool,
                        scale_prior_dof: float = math.inf,
                        band_floor: float = 0.0, prediction: str = "poles") -> Decision | None:
    """Stop, next placement or budget stop of the structural mode (module doc); None: let
    the joint design decide. ``prediction``: the changes' and the placement's, ``"poles"``
    or ``"measured"`` (:func:`structural_pool_of`; the decision's note or message says when
    ``"measured"`` fell back to the poles)."""
    pool = structural_pool_of(config, state, width, scale_prior_dof, prediction)
    if pool is None:
        return None
    rec = state.history[-1]
    said = _pool_note(pool, prediction)
    if (band_within_threshold(config, pool.metrics, band_sigma, band_floor)
            and within_threshold(config, metrics_of(config, rec))
            and pool.support >= min_support - 1e-9 and pool.consistency <= CONSISTENCY_CHI2):
        return _stop(config, state, pool, True,
                     f"the structural pool's +-{band_sigma:g} sigma band at the flown gains is "
                     f"inside the threshold, the maneuver flown there measures inside it and "
                     f"{pool.support:.2g} maneuvers support it, after {len(state.history)} "
                     f"maneuvers{said}")
    if len(state.history) >= config.max_maneuvers:
        return _stop(config, state, pool, False,
                     f"not converged within the budget of {config.max_maneuvers} maneuvers"
                     f"{said}")
    try:
        prop = placement_proposal(config, rec, with_delay, pool.metrics,
                                  measured=prediction == "measured")
    except IdentificationError:
        return None
    if prop is None:
        return None
    note = "pole placement on the latest model (structural mode)"
    if prediction == "measured" and prop.method == "measured_placement":
        note = ("placement on the latest maneuver's measured response re-closed (structural "
                f"mode{said})")
    elif prediction == "measured":
        note = (f"pole placement on the latest model (structural mode{said}; the measured "
                "response's placement was not available)")
    return ManeuverPlan(len(state.history), "update", prop.gains_to, prop.gains_from,
                        config.tau_hold(state), proposal=prop, note=note)


def _pool_note(pool: StructuralPool, prediction: str) -> str:
    """What predicted the pool's changes, when the scenario asked for ``"measured"``."""
    if prediction != "measured":
        return ""
    if pool.prediction == "measured":
        return "; changes from the measured response re-closed"
    return "; changes from the delayed loop's poles (no measured response, or its re-close failed)"


def _stop(config: TunerConfig, state: TunerState, pool: StructuralPool, converged: bool,
          message: str) -> Stop:
    rec = state.history[-1]
    gain_cov = _gain_cov(config, state, pool)
    p_in = probability_inside(pool.metrics, config.targets, config.thresholds)
    return Stop("statistical" if converged else "budget", converged, rec.plan.gains,
                pool.metrics, gain_cov, f"{message}; P(true metrics inside) = {p_in:.3f}",
                probability_inside=p_in)


def _gain_cov(config: TunerConfig, state: TunerState, pool: StructuralPool) -> FloatArray | None:
    """cov(k) of the gains meeting the target, (S' R^-1 S)^-1 with the structural S."""
    rec = state.history[-1]
    tau = rec.observation.tau_s if rec.observation.tau_s is not None else state.tau_hold_s
    if rec.observation.model is None or config.feedback is None or tau is None:
        return None
    try:
        s = structural_jacobian(rec.observation.model, config.feedback, rec.plan.gains, tau)
    except IdentificationError:
        return None
    r_inv = np.linalg.pinv(pool.metrics.cov)
    return np.asarray(np.linalg.pinv(s.T @ r_inv @ s), dtype=np.float64)
