"""The steps strategies are made of: pooling, finite differences, Gauss-Newton, placement.

Pure functions of a :class:`~groundtune.core.tuner_config.TunerConfig` and estimates (J.
Grauer, "A Learn-to-Fly Approach for Adaptively Tuning Flight Control Systems", Eq. 8-12):

- :func:`gauss_newton`: one limited step on J(k) = 1/2 nu' R^-1 nu + 1/2 ln|R|,
  nu = gamma_d - gamma(k): M = S' R^-1 S, dk = M^-1 S' R^-1 nu, cov(k) = M^-1, scaled down so
  that no gain moves more than its ``max_step``, then clipped into the bounds
  (:func:`limited_proposal`);
- :func:`finite_difference_sensitivity` (backward or central) and :func:`broyden_update`;
- :func:`placement_proposal`: pole placement on an identified model, limited the same way;
- :func:`pooled_estimate` and the stop tests :func:`within_threshold`,
  :func:`band_within_threshold`;
- history helpers shared by the strategies (:func:`baseline_index`, :func:`pooled_at`, ...).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from groundtune.core.delayed_placement import place_gains_delayed
from groundtune.core.measured_reclose import place_gains_measured
from groundtune.core.placement import place_gains
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_types import (
    GainProposal,
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Sensitivity,
    TunerState,
)
from groundtune.errors import IdentificationError

__all__ = [
    "within_threshold",
    "band_within_threshold",
    "pooled_estimate",
    "finite_difference_sensitivity",
    "gauss_newton",
    "limited_proposal",
    "broyden_update",
    "placement_proposal",
    "placement_update_plan",
    "first_plan",
    "baseline_index",
    "metrics_of",
    "pooled_at",
    "last_gain_cov",
]

FloatArray = NDArray[np.float64]


def within_threshold(config: TunerConfig, est: MetricEstimate) -> bool:
    """Every metric within its relative threshold of the target (point estimate)."""
    err = np.abs(est.values - np.asarray(config.targets))
    return bool(np.all(err <= np.asarray(config.thresholds) * np.abs(config.targets)))


def band_within_threshold(config: TunerConfig, est: MetricEstimate, band_sigma: float,
                          band_floor: float = 0.0) -> bool:
    """The +-``band_sigma`` band of every metric inside its threshold band around the target.

    ``band_floor`` > 0: each metric's sigma is floored in quadrature by that fraction of its
    target, sigma_eff = sqrt(sigma^2 + (band_floor |target|)^2) (a systematic error of the
    identifier no pooling removes); 0: the reported sigma as it is.
    """
    targets = np.asarray(config.targets)
    sigma = est.sigma
    if band_floor > 0.0:
        sigma = np.sqrt(sigma ** 2 + (band_floor * np.abs(targets)) ** 2)
    err = np.abs(est.values - targets) + band_sigma * sigma
    return bool(np.all(err <= np.asarray(config.thresholds) * np.abs(targets)))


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


# --- limits ---------------------------------------------------------------------------------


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



def broyden_update(sens: FloatArray, dk: FloatArray, dgamma: FloatArray) -> FloatArray:
    """Rank-one (Broyden) correction of S so that S_new dk = dgamma."""
    return np.asarray(sens + np.outer(dgamma - sens @ dk, dk) / float(dk @ dk), dtype=np.float64)



def placement_proposal(config: TunerConfig, rec: ManeuverRecord,
                       with_delay: bool = False,
                       anchor: MetricEstimate | None = None,
                       measured: bool = False) -> GainProposal | None:
    """Pole placement on the model identified in ``rec``, limited by max_step and the bounds.

    ``with_delay``: the loop at the new gains with the maneuver's delay in the feedback path
    (:func:`groundtune.core.delayed_placement.place_gains_delayed`, anchored at the identified
    model), the delay-free placement when the maneuver has no delay or that does not converge.
    ``anchor``: with the delay, the metrics at ``rec``'s gains to place from instead of the
    model's own (e.g. an estimate pooled over several maneuvers there).
    ``measured``: solve on the maneuver's measured response re-closed at the new gains instead
    (:func:`groundtune.core.measured_reclose.place_gains_measured`, from the placement above;
    method ``"measured_placement"``), that placement when the maneuver has no measured
    response or the solve fails.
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
    placed, method = _placed(config, rec, goal["zeta"], omega, with_delay, anchor)
    if measured:
        placed, method = _placed_measured(config, rec, goal["zeta"], omega, anchor,
                                          placed, method)
    k0 = np.asarray(rec.plan.gains)
    nu = np.asarray(config.targets) - (metrics_of(config, rec) if anchor is None
                                       else anchor).values
    nan_cov: FloatArray = np.full((k0.size, k0.size), np.nan)
    return limited_proposal(config, rec.plan.gains, placed - k0, method, math.nan, nu,
                            nan_cov, None)


def _placed(config: TunerConfig, rec: ManeuverRecord, zeta: float, omega: float,
            with_delay: bool, anchor: MetricEstimate | None = None) -> tuple[FloatArray, str]:
    model, feedback = rec.observation.model, config.feedback
    assert model is not None and feedback is not None
    tau = rec.observation.tau_s
    at_k0 = None if anchor is None else _zeta_omega_of(config, anchor)
    if with_delay and tau is not None and tau > 0.0:
        try:
            return (place_gains_delayed(model, feedback, rec.plan.gains, zeta, omega, tau,
                                        anchor=at_k0),
                    "pole_placement_delayed")
        except IdentificationError:
            pass
    return place_gains(model, feedback, rec.plan.gains, zeta, omega), "pole_placement"


def _placed_measured(config: TunerConfig, rec: ManeuverRecord, zeta: float, omega: float,
                     anchor: MetricEstimate | None, placed: FloatArray, method: str
                     ) -> tuple[FloatArray, str]:
    """The measured response's placement from ``placed`` (``placed, method`` as they are
    without a measured response, identified LOES or delay, or when it fails)."""
    obs, feedback = rec.observation, config.feedback
    assert obs.model is not None and feedback is not None
    if (obs.response is None or obs.theta is None or np.size(obs.theta) != 6
            or obs.tau_s is None):
        return placed, method
    a = np.asarray(obs.model.a_matrix, dtype=np.float64)
    own = (-float(np.trace(a)) / (2.0 * math.sqrt(max(float(np.linalg.det(a)), 1e-300))),
           math.sqrt(max(float(np.linalg.det(a)), 0.0)))
    at_k0 = None if anchor is None else _zeta_omega_of(config, anchor)
    start = np.concatenate((np.asarray(obs.theta, dtype=np.float64), [obs.tau_s]))
    try:
        return (place_gains_measured(obs.response, feedback, rec.plan.gains, zeta, omega,
                                     start, own if at_k0 is None else at_k0, placed),
                "measured_placement")
    except (IdentificationError, np.linalg.LinAlgError):
        return placed, method


def _zeta_omega_of(config: TunerConfig, est: MetricEstimate) -> tuple[float, float] | None:
    """(zeta, omega_n) of an estimate in the config's metric names (None without both)."""
    names = list(config.metric_names)
    omega = next((n for n in ("omega_n_rad_s", "omega_n") if n in names), None)
    if "zeta" not in names or omega is None:
        return None
    return float(est.values[names.index("zeta")]), float(est.values[names.index(omega)])


def placement_update_plan(config: TunerConfig, state: TunerState,
                          prop: GainProposal) -> ManeuverPlan:
    """The first update: fly the pole-placement ``prop`` made on the maneuver-1 model."""
    return ManeuverPlan(len(state.history), "update", prop.gains_to, prop.gains_from,
                        config.tau_hold(state),
                        note="first update by pole placement on the identified model",
                        proposal=prop)


# --- the history ----------------------------------------------------------------------------


def first_plan(state: TunerState) -> ManeuverPlan:
    """Maneuver 1: the start gains, role ``baseline``, delay estimated."""
    k0 = tuple(float(k) for k in state.start_gains)
    return ManeuverPlan(0, "baseline", k0, k0, None, note="maneuver 1 at the start gains")


def baseline_index(state: TunerState) -> int:
    """Index of the latest maneuver that is not a perturbation."""
    for i in range(len(state.history) - 1, -1, -1):
        if state.history[i].plan.role != "perturbation":
            return i
    raise ValueError("no baseline maneuver in the history")


def metrics_of(config: TunerConfig, rec: ManeuverRecord) -> MetricEstimate:
    """The tuned metrics (``config.metric_names``) identified on one maneuver."""
    return rec.observation.metrics.select(config.metric_names)


def pooled_at(config: TunerConfig, state: TunerState, gains: tuple[float, ...]) -> MetricEstimate:
    """The estimate pooled over the baseline/update maneuvers flown at ``gains``."""
    same = [metrics_of(config, r) for r in state.history
            if r.plan.role != "perturbation" and r.plan.gains == gains]
    return same[0] if len(same) == 1 else pooled_estimate(same)


def last_gain_cov(state: TunerState) -> FloatArray | None:
    """cov(k) of the latest Gauss-Newton step (None if none was taken)."""
    for rec in reversed(state.history):
        p = rec.plan.proposal
        if p is not None and p.method == "gauss_newton":
            return p.gain_cov
    return None
