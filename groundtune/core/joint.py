"""The ``model_based`` strategy: one gain-parameterised closed-loop LOES fitted to all maneuvers.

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
It also absorbs what the affine model cannot fit near the latest gains. The model is
identifiable once the gains flown span an affine space of dimension
n (at least n + 1 gain sets not on one hyperplane).

**Metrics from the model.** gamma(k) = g(theta(k)) with g the metric map of the identifier
(det/trace of A(k)); cov(gamma(k)) by the unscented transform of cov(theta(k)) =
X(k) cov(beta) X(k)'; d gamma / d k = (d g / d theta) Theta analytically (the closed form of
d zeta, d omega_n by d tr A, d det A for ``zeta_wn``; a central difference of the smooth map
g for other metric sets) -- no finite differences of noisy estimates.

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
metric lies inside its threshold: stop, report those gains, gamma(k) with its covariance and
the probability that the true metrics are inside (Gaussian, deterministic quadrature).
Otherwise fly the next Levenberg-Marquardt gains; the budget ends it in any case.

Every decision is a pure function of the history (journal resume and replay).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.metrics import METRIC_SETS, estimate_metrics, metric_function
from groundtune.core.tuner import (
    Decision,
    GainProposal,
    ManeuverPlan,
    MetricEstimate,
    Sensitivity,
    Stop,
    TunerConfig,
    TunerState,
    placement_plan,
    placement_proposal,
)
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
    "joint_model_of",
    "decide_model_based",
]

FloatArray = NDArray[np.float64]

_LM_ITERATIONS = 30
_EXTRAPOLATION = 4.0  # largest growth of the predicted metric sigma over one step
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
    """

    gain_ref: FloatArray
    theta0: FloatArray
    slopes: FloatArray
    cov: FloatArray
    chi2: float
    dof: int
    scale: float
    n_maneuvers: int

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
    func = metric_function(set_name)
    jac = np.empty((func(th).size, th.size))
    for j in range(th.size):
        h = 1e-6 * max(1.0, abs(th[j]))
        e = np.zeros_like(th)
        e[j] = h
        jac[:, j] = (func(th + e) - func(th - e)) / (2.0 * h)
    return jac


def _metric_index(config: TunerConfig) -> list[int]:
    names = METRIC_SETS[config.metric_set][0]
    missing = [m for m in config.metric_names if m not in names]
    if missing:
        raise IdentificationError(
            f"metrics {missing} are not in the metric set {config.metric_set!r} ({names})")
    return [names.index(m) for m in config.metric_names]


def predict(model: JointModel, gains: Sequence[float] | FloatArray,
            config: TunerConfig) -> JointPrediction:
    """gamma(k), cov(gamma(k)) and d gamma / d k of the joint model at ``gains``."""
    idx = _metric_index(config)
    theta, cov = model.theta_at(gains), model.theta_cov_at(gains)
    est = estimate_metrics(theta, cov, config.metric_set)
    values = np.asarray(est.values)[idx]
    r = np.asarray(est.cov)[np.ix_(idx, idx)]
    jac = metric_jacobian(theta, config.metric_set)[idx] @ model.slopes
    return JointPrediction(tuple(float(g) for g in gains),
                           MetricEstimate(config.metric_names, values, r), jac, theta, cov)


def _gamma(model: JointModel, gains: FloatArray, config: TunerConfig) -> FloatArray:
    theta = model.theta_at(gains)
    return np.asarray(metric_function(config.metric_set)(theta)[_metric_index(config)])


def _jac(model: JointModel, gains: FloatArray, config: TunerConfig) -> FloatArray:
    theta = model.theta_at(gains)
    return np.asarray(metric_jacobian(theta, config.metric_set)[_metric_index(config)]
                      @ model.slopes)


def levenberg_marquardt(model: JointModel, config: TunerConfig,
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
    cost = _cost(model, k, config, target, tol)
    lam = damping
    for _ in range(_LM_ITERATIONS):
        jw = _jac(model, k, config) / tol[:, None]
        rw = (target - _gamma(model, k, config)) / tol
        h = jw.T @ jw
        step = np.linalg.solve(h + lam * np.diag(np.diag(h) + 1e-12), jw.T @ rw)
        trial = np.clip(k + step, config.lower, config.upper)
        c_trial = _cost(model, trial, config, target, tol)
        if c_trial < cost:
            k, cost, lam = trial, c_trial, lam / 3.0
            if float(np.max(np.abs(step))) < 1e-10:
                break
        else:
            lam *= 4.0
    return k


def _cost(model: JointModel, k: FloatArray, config: TunerConfig, target: FloatArray,
          tol: FloatArray) -> float:
    try:
        nu = (target - _gamma(model, k, config)) / tol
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


# --- the strategy ---------------------------------------------------------------------------


def decide_model_based(config: TunerConfig, state: TunerState) -> Decision:
    """The next maneuver or the stop of the ``model_based`` strategy (module doc)."""
    hist = state.history
    if not hist:
        k0 = tuple(float(k) for k in state.start_gains)
        return ManeuverPlan(0, "baseline", k0, k0, None, note="maneuver 1 at the start gains")
    if len(hist) == 1 and config.first_update == "pole_placement" and config.feedback:
        plan = placement_plan(config, state)
        if isinstance(plan, ManeuverPlan) or len(hist) >= config.max_maneuvers:
            return plan
    flown = [r.plan.gains for r in hist]
    if gain_design_rank(flown) < len(config.gain_names):
        if len(hist) >= config.max_maneuvers:
            return _stop(config, state, None, "budget", "joint model never identifiable")
        probe = _probe_plan(config, state)
        return _approach_plan(config, state, probe) or probe
    model = joint_model_of(config, state)
    latest = hist[-1].plan.gains
    pred = predict(model, latest, config)
    if _band_inside(config, pred.metrics):
        return _stop(config, state, model, "statistical",
                     f"the joint model's +-{config.band_sigma:g} sigma band at the flown gains "
                     f"is inside the threshold after {len(hist)} maneuvers")
    if len(hist) >= config.max_maneuvers:
        return _stop(config, state, model, "budget",
                     f"not converged within the budget of {config.max_maneuvers} maneuvers")
    return _update_plan(config, state, model, pred)


def joint_model_of(config: TunerConfig, state: TunerState) -> JointModel:
    """The joint model of every maneuver in the history, expanded around the latest gains.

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
    factors = locality_factors(gains, latest, config.max_step, config.locality)
    return fit_joint(gains, thetas, covs, latest, config.scale_prior_dof, factors)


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


def _band_inside(config: TunerConfig, est: MetricEstimate) -> bool:
    err = np.abs(est.values - np.asarray(config.targets)) + config.band_sigma * est.sigma
    return bool(np.all(err <= np.asarray(config.thresholds) * np.abs(config.targets)))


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
    step = u * unit * config.probe_scale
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
        prop = placement_proposal(config, rec)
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
    latest = np.asarray(state.history[-1].plan.gains, dtype=np.float64)
    best = levenberg_marquardt(model, config, latest, config.lm_damping)
    raw = best - latest
    ratios = np.abs(raw) / np.asarray(config.max_step)
    reach = max(float(np.max(ratios)), float(np.linalg.norm(ratios)) / config.trust_radius)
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
            sigma = predict(model, new, config).metrics.sigma / tol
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
    pred = predict(model, gains, config)
    p_in = probability_inside(pred.metrics, config.targets, config.thresholds)
    ok = reason == "statistical"
    return Stop("statistical" if ok else "budget", ok, gains, pred.metrics, _gain_cov(pred),
                f"{msg}; P(true metrics inside) = {p_in:.3f}", probability_inside=p_in)
