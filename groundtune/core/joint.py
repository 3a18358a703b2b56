"""The joint model: one gain-parameterised closed-loop LOES fitted to all maneuvers.

Theory of operation
-------------------
**Joint model.** Every identified maneuver i, flown at gains k_i, gives the closed-loop LOES
parameters theta_i (6,) with covariance P_i. The joint model is locally affine in the gains,

    theta(k) = theta_0 + Theta (k - k_ref),

with no assumption about how the gains enter the control law (for a static linear feedback
the closed-loop derivatives are exactly affine; with delays and filters approximately so).
beta = [theta_0, vec(Theta)] (row-major) is the generalised least-squares fit of the stacked
theta_i = X(k_i) beta + e_i, X(k) = [I, I (x) (k - k_ref)'], weights P_i^-1:

    F = sum X_i' P_i^-1 X_i,   beta = F^-1 sum X_i' P_i^-1 theta_i,   cov(beta) = s^2 F^-1.

Each maneuver's P_i is first inflated by ``1 + (d_i / rho)^4`` (:func:`locality_factors`, d_i
the distance of k_i from the latest gains in units of max_step, rho = ``locality``): the
closed-loop LOES of the SITL is far from affine over the whole tuning range (the kq-kalpha
interaction moves M_alpha by ~30 % over the paper's range), so far maneuvers pin the slopes
but not the local value.

The variance factor s^2 rescales the reported covariances to the scatter the fit sees. With
correct covariances maneuver i's residual r_i = theta_i - X_i beta has
E[r_i' W_i r_i] = p - tr(W_i X_i F^-1 X_i') (p minus its leverage), W_i = (f_i P_i)^-1, so

    s^2 = (nu_0 + sum_i chi2_i / f_i) / (nu_0 + sum_i (p - lev_i) / f_i),

each maneuver's estimate of the scale weighted by 1 / f_i: far maneuvers, whose residuals
carry the affine model's error rather than noise, count little. nu_0 is the prior weight of
the reported scale (``scale_prior_dof``; infinity: trust the reported covariances as they are).
It also absorbs what the affine model cannot fit near the latest gains.

**Pooled weights, metric scales** (:mod:`groundtune.core.joint_weights`, the ``model_based``
strategy's ``joint_weights`` and ``joint_scale``): every P_i replaced by one pooled matrix, and
the variance factor taken per metric (``metric_scale``, applied by :func:`predict`). The model is
identifiable once the gains flown span an affine space of dimension
n (at least n + 1 gain sets not on one hyperplane).

**Metrics from the model.** gamma(k) = g(theta(k)) with g the metric map of the identifier
(det/trace of A(k)); cov(gamma(k)) by the unscented transform of cov(theta(k)) =
X(k) cov(beta) X(k)'; d gamma / d k = (d g / d theta) Theta analytically (the closed form of
d zeta, d omega_n by d tr A, d det A for ``zeta_wn``; a central difference of the smooth map
g for other metric sets) -- no finite differences of noisy estimates.

Its user is the ``model_based`` strategy (:mod:`groundtune.core.strategies.model_based`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.gauss_newton import central_jacobian
from groundtune.core.metrics import METRIC_SETS, estimate_metrics, metric_function
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_types import MetricEstimate
from groundtune.errors import DataError, IdentificationError

__all__ = [
    "JointModel",
    "JointPrediction",
    "fit_joint",
    "predict",
    "metric_jacobian",
    "levenberg_marquardt",
    "probability_inside",
    "gain_design_rank",
    "locality_factors",
]

FloatArray = NDArray[np.float64]

_LM_ITERATIONS = 30
_GAUSS_NODES = 48  # Gauss-Legendre nodes per dimension of probability_inside


@dataclass(frozen=True)
class JointModel:
    """A gain-parameterised closed-loop LOES fitted to several maneuvers.

    Attributes
    ----------
    gain_ref : (n,) gains the affine model is expanded around.
    theta0 : (p,) parameters at ``gain_ref``.
    slopes : (p, n) Theta = d theta / d k [theta units per gain unit].
    cov : (p (n + 1), p (n + 1)) covariance of beta = [theta0, vec(slopes) row-major],
        already multiplied by ``scale``.
    chi2 : residual sum of squares of the fit, each maneuver's weighted by 1 / f_i (module doc).
    dof : observations minus parameters of the fit.
    scale : variance factor s^2 applied to the reported covariances.
    n_maneuvers : maneuvers in the fit.
    metric_scale : (m,) per metric of the identifier's metric set, the factor its variance
        from ``cov`` is multiplied by in :func:`predict` (the metric's own variance factor
        over ``scale``, :func:`groundtune.core.joint_weights.with_metric_scales`); None: 1.
    """

    gain_ref: FloatArray
    theta0: FloatArray
    slopes: FloatArray
    cov: FloatArray
    chi2: float
    dof: int
    scale: float
    n_maneuvers: int
    metric_scale: FloatArray | None = None

    def regressor(self, gains: Sequence[float] | FloatArray) -> FloatArray:
        """X(k), (p, p (n + 1)): theta(k) = X(k) beta."""
        return _regressor(self.theta0.size, np.asarray(gains, dtype=np.float64) - self.gain_ref)

    def theta_at(self, gains: Sequence[float] | FloatArray) -> FloatArray:
        """theta(k) (p,)."""
        dk = np.asarray(gains, dtype=np.float64) - self.gain_ref
        return np.asarray(self.theta0 + self.slopes @ dk, dtype=np.float64)

    def theta_cov_at(self, gains: Sequence[float] | FloatArray) -> FloatArray:
        """cov(theta(k)) (p, p) = X(k) cov(beta) X(k)'."""
        x = self.regressor(gains)
        c = x @ self.cov @ x.T
        return np.asarray(0.5 * (c + c.T), dtype=np.float64)


@dataclass(frozen=True)
class JointPrediction:
    """The joint model evaluated at one gain set.

    Attributes
    ----------
    gains : (n,) the gains.
    metrics : gamma(k) with its covariance (unscented transform of cov(theta(k))).
    jacobian : (m, n) d gamma / d k at k, analytic.
    theta, theta_cov : theta(k) and its covariance.
    """

    gains: tuple[float, ...]
    metrics: MetricEstimate
    jacobian: FloatArray
    theta: FloatArray
    theta_cov: FloatArray


def _regressor(p: int, dk: FloatArray) -> FloatArray:
    return np.hstack([np.eye(p), np.kron(np.eye(p), dk.reshape(1, -1))])


def gain_design_rank(gains: Sequence[Sequence[float]] | FloatArray) -> int:
    """Dimension of the affine span of the gain sets flown (n when the model is identifiable)."""
    k = np.asarray(gains, dtype=np.float64)
    if k.shape[0] < 2:
        return 0
    return int(np.linalg.matrix_rank(k[1:] - k[0], tol=1e-9))


def fit_joint(
    gains: Sequence[Sequence[float]],
    thetas: Sequence[FloatArray],
    covs: Sequence[FloatArray],
    gain_ref: Sequence[float],
    scale_prior_dof: float = math.inf,
    inflation: Sequence[float] | FloatArray | None = None,
) -> JointModel:
    """Generalised least-squares fit of theta(k) = theta_0 + Theta (k - k_ref) (module doc).

    Parameters
    ----------
    gains : N gain sets flown, (N, n).
    thetas : N identified parameter vectors (p,).
    covs : N covariances (p, p) of ``thetas``.
    gain_ref : (n,) expansion point.
    scale_prior_dof : nu_0 of the variance factor (``inf``: s^2 = 1).
    inflation : (N,) factors f_i >= 1 multiplying ``covs`` (:func:`locality_factors`); they
        also weight each maneuver's share in s^2 by 1 / f_i (module doc).

    Raises
    ------
    IdentificationError
        If the gain sets do not span n dimensions or the covariances are singular.
    DataError
        If the shapes do not match.
    """
    k = np.asarray(gains, dtype=np.float64)
    ref = np.asarray(gain_ref, dtype=np.float64)
    if k.ndim != 2 or len(thetas) != k.shape[0] or len(covs) != k.shape[0]:
        raise DataError(f"joint fit: {k.shape} gains, {len(thetas)} thetas, {len(covs)} covs")
    n, p = k.shape[1], int(np.asarray(thetas[0]).size)
    if gain_design_rank(k) < n:
        raise IdentificationError(
            f"joint model not identifiable: {k.shape[0]} gain sets span "
            f"{gain_design_rank(k)} of {n} dimensions")
    f = np.ones(k.shape[0]) if inflation is None else np.asarray(inflation, dtype=np.float64)
    covs = [fi * np.asarray(c, dtype=np.float64) for fi, c in zip(f, covs, strict=True)]
    info, rhs, weights = _normal_equations(k, ref, thetas, covs, p)
    cov0: FloatArray = np.asarray(np.linalg.inv(info), dtype=np.float64)
    beta = cov0 @ rhs
    chi2, expected = 0.0, 0.0
    for ki, th, w, fi in zip(k, thetas, weights, f, strict=True):
        x = _regressor(p, ki - ref)
        r = np.asarray(th, dtype=np.float64) - x @ beta
        leverage = float(np.trace(w @ x @ cov0 @ x.T))
        chi2 += float(r @ w @ r) / fi
        expected += (p - leverage) / fi
    dof = p * k.shape[0] - beta.size
    scale = _variance_factor(chi2, expected, scale_prior_dof)
    return JointModel(ref, beta[:p].copy(), beta[p:].reshape(p, n), scale * cov0, chi2, dof,
                      scale, k.shape[0])


def _normal_equations(k: FloatArray, ref: FloatArray, thetas: Sequence[FloatArray],
                      covs: Sequence[FloatArray], p: int
                      ) -> tuple[FloatArray, FloatArray, list[FloatArray]]:
    size = p * (k.shape[1] + 1)
    info, rhs = np.zeros((size, size)), np.zeros(size)
    weights: list[FloatArray] = []
    for ki, th, c in zip(k, thetas, covs, strict=True):
        c = np.asarray(c, dtype=np.float64)
        if c.shape != (p, p) or not np.all(np.isfinite(c)):
            raise IdentificationError(f"joint fit: a theta covariance is {c.shape} or not finite")
        w: FloatArray = np.asarray(np.linalg.inv(0.5 * (c + c.T)), dtype=np.float64)
        x = _regressor(p, ki - ref)
        info += x.T @ w @ x
        rhs += x.T @ w @ np.asarray(th, dtype=np.float64)
        weights.append(w)
    return info, rhs, weights


def _variance_factor(chi2: float, expected: float, prior_dof: float) -> float:
    if math.isinf(prior_dof) or max(expected, 0.0) + prior_dof <= 1e-9:
        return 1.0
    return (prior_dof + chi2) / (prior_dof + max(expected, 0.0))


def metric_jacobian(theta: FloatArray, set_name: str) -> FloatArray:
    """d gamma / d theta (m, p) of a metric set at theta.

    Closed form for ``zeta_wn`` (omega_n = sqrt(det A), zeta = -tr A / (2 omega_n)); a central
    difference of the (noise-free, smooth) metric map otherwise.
    """
    th = np.asarray(theta, dtype=np.float64)
    if set_name == "zeta_wn":
        la, lq, _, ma, mq, _ = th
        tr, det = la + mq, la * mq - lq * ma
        if det <= 0.0:
            raise IdentificationError(f"det A = {det:.4g} <= 0: omega_n undefined")
        wn = math.sqrt(det)
        d_tr = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
        d_det = np.array([mq, -ma, 0.0, -lq, la, 0.0])
        d_wn = d_det / (2.0 * wn)
        d_zeta = -d_tr / (2.0 * wn) + tr / (2.0 * det) * d_wn
        return np.vstack([d_zeta, d_wn])
    return central_jacobian(metric_function(set_name), th)


def _metric_index(config: TunerConfig, metric_set: str) -> list[int]:
    names = METRIC_SETS[metric_set][0]
    missing = [m for m in config.metric_names if m not in names]
    if missing:
        raise IdentificationError(
            f"metrics {missing} are not in the metric set {metric_set!r} ({names})")
    return [names.index(m) for m in config.metric_names]


def predict(model: JointModel, gains: Sequence[float] | FloatArray, config: TunerConfig,
            metric_set: str) -> JointPrediction:
    """gamma(k), cov(gamma(k)) and d gamma / d k of the joint model at ``gains``
    (``config.metric_names`` of the identifier's ``metric_set``; cov(gamma) scaled by the
    model's ``metric_scale`` when it has one)."""
    idx = _metric_index(config, metric_set)
    theta, cov = model.theta_at(gains), model.theta_cov_at(gains)
    est = estimate_metrics(theta, cov, metric_set)
    values = np.asarray(est.values)[idx]
    full = np.asarray(est.cov)
    if model.metric_scale is not None:
        d = np.sqrt(np.asarray(model.metric_scale, dtype=np.float64))
        full = d[:, None] * full * d[None, :]
    r = full[np.ix_(idx, idx)]
    jac = metric_jacobian(theta, metric_set)[idx] @ model.slopes
    return JointPrediction(tuple(float(g) for g in gains),
                           MetricEstimate(config.metric_names, values, r), jac, theta, cov)


def _gamma(model: JointModel, gains: FloatArray, config: TunerConfig,
           metric_set: str) -> FloatArray:
    theta = model.theta_at(gains)
    return np.asarray(metric_function(metric_set)(theta)[_metric_index(config, metric_set)])


def _jac(model: JointModel, gains: FloatArray, config: TunerConfig,
         metric_set: str) -> FloatArray:
    theta = model.theta_at(gains)
    return np.asarray(metric_jacobian(theta, metric_set)[_metric_index(config, metric_set)]
                      @ model.slopes)


def levenberg_marquardt(model: JointModel, config: TunerConfig, metric_set: str,
                        start: Sequence[float] | FloatArray,
                        damping: float = 1e-2) -> FloatArray:
    """Gains minimising 1/2 nu' W nu on the joint model, from ``start``, inside the bounds.

    W = diag(1 / (threshold * target)^2). Marquardt's diagonal scaling; the damping is
    divided by 3 after an accepted step and multiplied by 4 after a rejected one; a trial
    point where the metrics are undefined (det A <= 0) is rejected.
    """
    k = np.clip(np.asarray(start, dtype=np.float64), config.lower, config.upper)
    tol = np.asarray(config.thresholds) * np.abs(config.targets)
    target = np.asarray(config.targets)
    cost = _cost(model, k, config, metric_set, target, tol)
    lam = damping
    for _ in range(_LM_ITERATIONS):
        jw = _jac(model, k, config, metric_set) / tol[:, None]
        rw = (target - _gamma(model, k, config, metric_set)) / tol
        h = jw.T @ jw
        step = np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-12), jw.T @ rw)
        trial = np.clip(k + step, config.lower, config.upper)
        c_trial = _cost(model, trial, config, metric_set, target, tol)
        if c_trial < cost:
            k, cost, lam = trial, c_trial, lam / 3.0
            if float(np.max(np.abs(step))) < 1e-10:
                break
        else:
            lam *= 4.0
    return k


def _cost(model: JointModel, k: FloatArray, config: TunerConfig, metric_set: str,
          target: FloatArray, tol: FloatArray) -> float:
    try:
        nu = (target - _gamma(model, k, config, metric_set)) / tol
    except IdentificationError:
        return math.inf
    c = 0.5 * float(nu @ nu)
    return c if math.isfinite(c) else math.inf


def probability_inside(est: MetricEstimate, targets: Sequence[float],
                       thresholds: Sequence[float]) -> float:
    """P(every metric within its relative threshold of the target), gamma ~ N(values, cov).

    Exact (Gauss-Legendre over the first metric's box, the conditional normal of the second)
    for one or two metrics; the product of the marginals (independence) for more.
    """
    from scipy.stats import norm

    t = np.asarray(targets, dtype=np.float64)
    half = np.asarray(thresholds) * np.abs(t)
    lo, hi = t - half, t + half
    mu, cov, sd = est.values, est.cov, est.sigma
    if mu.size != 2 or sd[0] <= 0.0 or sd[1] <= 0.0:
        return float(np.prod(norm.cdf((hi - mu) / sd) - norm.cdf((lo - mu) / sd)))
    nodes, w = np.polynomial.legendre.leggauss(_GAUSS_NODES)
    x = 0.5 * (hi[0] - lo[0]) * nodes + 0.5 * (hi[0] + lo[0])
    dens = norm.pdf(x, mu[0], sd[0]) * 0.5 * (hi[0] - lo[0])
    c_mean = mu[1] + cov[0, 1] / cov[0, 0] * (x - mu[0])
    c_sd = math.sqrt(max(cov[1, 1] - cov[0, 1] ** 2 / cov[0, 0], 1e-300))
    inner = norm.cdf((hi[1] - c_mean) / c_sd) - norm.cdf((lo[1] - c_mean) / c_sd)
    return float(np.clip(np.sum(w * dens * inner), 0.0, 1.0))


def locality_factors(gains: Sequence[Sequence[float]], centre: Sequence[float],
                     unit: Sequence[float], locality: float) -> FloatArray:
    """Covariance inflation 1 + (d / rho)^4 of each maneuver for the affine model's error.

    d is the distance of the maneuver's gains from ``centre`` in units of ``unit`` (per gain,
    the scenario's max_step) and rho = ``locality``: the error of an affine model grows with
    the square of the distance (the curvature of theta(k)), its variance with the fourth
    power; at d = rho it equals the maneuver's own noise. ``inf``: no inflation.
    """
    k = np.asarray(gains, dtype=np.float64)
    d = np.linalg.norm((k - np.asarray(centre)) / np.asarray(unit), axis=1)
    if math.isinf(locality):
        return np.ones(k.shape[0])
    return np.asarray(1.0 + (d / locality) ** 4, dtype=np.float64)
