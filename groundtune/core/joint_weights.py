"""Weights and variance factors of the joint fit for residual-based covariances (gusts).

Theory of operation
-------------------
:func:`groundtune.core.joint.fit_joint` weights maneuver i by its own (locality-inflated)
covariance P_i and rescales the result by one variance factor s^2 in theta space. Both
assume the reported P_i are the noise's, independent of the estimate. With the
residual-based covariances in gusts (``identification.covariance = "residual_local"``) they
are not (docs/turbulence.md, ``bench/turbulence_pooling.py``):

**Pooled weights** (:func:`pooled_covariances`, ``strategy.joint_weights = "pooled"``). In the
3 m/s SITL sessions the size of P_i (log det) correlates +0.3 to +0.6 with the maneuver's
metric error: an estimate above the truth reports a larger covariance. GLS then leans on the
low estimates: at the final gains the joint estimate was 0.9-2.2 % (zeta) and 1.1-2.9 %
(omega_n) below the truth in 5 of 6 sessions while the maneuvers near there were unbiased,
and the affine model's own error (the fit of the truth's thetas) was <= 0.13 %. Every P_i is
replaced by one matrix, the mean of all P_j weighted by the locality weights 1 / f_j: no
weight depends on its own maneuver's noise (with a common matrix the fit is weighted least
squares per parameter, the weights 1 / f_i only); the error went to -0.1 to +0.4 % where the
maneuvers near the final gains were unbiased.

**Metric scales** (:func:`with_metric_scales`, ``strategy.joint_scale = "metrics"``). s^2 is
the chi-square of the residuals over all six parameters; the stop rule reads the metrics'
band, whose scatter differs (the residual covariance holds the LOES misfit, which is largest
where zeta's information is: its sigma is 1.4x the scatter, omega_n's 1.1x). For each metric
j with gradient c_j = d gamma_j / d theta at the fit's theta_0, the same estimator as s^2 on
the residuals projected on c_j,

    s_j^2 = (nu_0 + sum_i (c_j' r_i)^2 / (c_j' f_i P_i c_j) / f_i)
            / (nu_0 + sum_i (1 - c_j' X_i F^-1 X_i' c_j / (c_j' f_i P_i c_j)) / f_i),

replaces s^2 for that metric: the model's ``metric_scale`` is s_j^2 / s^2 (its cov already
holds s^2), applied to the metric covariance by :func:`groundtune.core.joint.predict`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.joint import JointModel, metric_jacobian
from groundtune.errors import DataError

__all__ = ["pooled_covariances", "metric_variance_factors", "with_metric_scales"]

FloatArray = NDArray[np.float64]


def pooled_covariances(covs: Sequence[FloatArray], inflation: Sequence[float] | FloatArray
                       ) -> list[FloatArray]:
    """Every maneuver's covariance replaced by sum_j P_j / f_j / sum_j 1 / f_j (module doc).

    ``inflation`` are the locality factors f_j >= 1 the fit also applies: the pooled matrix
    is the covariance of a maneuver near the latest gains, whatever each one reported.
    """
    w = _weights(inflation, len(covs))
    total = np.zeros_like(np.asarray(covs[0], dtype=np.float64))
    for wi, c in zip(w, covs, strict=True):
        total += wi * np.asarray(c, dtype=np.float64)
    pooled = total / float(np.sum(w))
    return [np.asarray(0.5 * (pooled + pooled.T), dtype=np.float64) for _ in covs]


def _weights(inflation: Sequence[float] | FloatArray, n: int) -> FloatArray:
    f = np.asarray(inflation, dtype=np.float64)
    if f.shape != (n,) or not np.all(np.isfinite(f)) or not np.all(f > 0.0):
        raise DataError(f"joint weights: {n} maneuvers, inflation {f.shape} (finite, > 0)")
    return np.asarray(1.0 / f, dtype=np.float64)


def metric_variance_factors(model: JointModel, gains: Sequence[Sequence[float]],
                            thetas: Sequence[FloatArray], covs: Sequence[FloatArray],
                            inflation: Sequence[float] | FloatArray, metric_set: str,
                            prior_dof: float) -> FloatArray:
    """s_j^2 of every metric of ``metric_set`` (module doc) for ``model`` fitted to these
    maneuvers with these covariances (before inflation) and locality factors."""
    w = _weights(inflation, len(covs))
    if math.isinf(prior_dof):
        return np.ones(metric_jacobian(model.theta0, metric_set).shape[0])
    grad = metric_jacobian(model.theta0, metric_set)
    cov0 = model.cov / model.scale
    beta = np.concatenate([model.theta0, model.slopes.reshape(-1)])
    chi2, expected = np.zeros(grad.shape[0]), np.zeros(grad.shape[0])
    for k, th, c, wi in zip(gains, thetas, covs, w, strict=True):
        x = model.regressor(k)
        r = np.asarray(th, dtype=np.float64) - x @ beta
        v = np.einsum("jp,pq,jq->j", grad, np.asarray(c, dtype=np.float64) / wi, grad)
        lev = np.einsum("jp,pq,jq->j", grad, x @ cov0 @ x.T, grad) / v
        chi2 += wi * (grad @ r) ** 2 / v
        expected += wi * (1.0 - lev)
    return np.asarray((prior_dof + chi2) / (prior_dof + np.maximum(expected, 0.0)),
                      dtype=np.float64)


def with_metric_scales(model: JointModel, gains: Sequence[Sequence[float]],
                       thetas: Sequence[FloatArray], covs: Sequence[FloatArray],
                       inflation: Sequence[float] | FloatArray, metric_set: str,
                       prior_dof: float) -> JointModel:
    """``model`` with ``metric_scale`` = s_j^2 / s^2 (module doc)."""
    factors = metric_variance_factors(model, gains, thetas, covs, inflation, metric_set,
                                      prior_dof)
    return replace(model, metric_scale=np.asarray(factors / model.scale, dtype=np.float64))
