"""The joint fit's metric bands under serially correlated maneuver errors (gusts, issue 15).

Theory of operation
-------------------
The variance factors of :mod:`groundtune.core.joint_weights` treat the maneuvers' errors as
independent. In gusts they are not: the Dryden gusts are slow, and the phugoid and the airspeed
wander carry from one maneuver into the next, so consecutive maneuvers of one flight err
alike (8-maneuver block means of the per-maneuver errors vary 1.7x more than independent ones
would, ``bench/turbulence_pooling.py``). The joint estimate at the latest gains is, for every
metric j, about a weighted sum sum_i a_i e_i of the maneuvers' errors with a_i proportional to
the locality weight 1 / f_i; with correlated errors its variance is

    var(sum_i a_i e_i) = sum_i sum_k a_i a_k cov(e_i, e_k),

not sum_i a_i^2 var(e_i). With u_i = sqrt(w_i) z_i, z_i = c_j' r_i / sqrt(c_j' f_i P_i c_j)
the standardized residual of maneuver i on metric j (the same as the variance factor's,
w_i = 1 / f_i), in flight order, the ratio of the two is estimated by the Newey-West
(Bartlett-kernel) long-run variance over the plain one,

    h_j = (sum_i u_i^2 + 2 sum_{l=1}^{L} (1 - l / (L + 1)) sum_i u_i u_{i+l}) / sum_i u_i^2,

floored at 1 (the band only widens: residuals of a fit are negatively correlated through the
fit itself, and a ratio below 1 would be that, not the flight). L is the ``lags`` parameter
(``strategy.joint_serial_lags``). The metric's variance factor is multiplied by h_j
(``strategy.joint_serial = "hac"``, :func:`with_serial_scales`); ``"none"`` leaves the model
as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.joint import JointModel, metric_jacobian
from groundtune.errors import DataError

__all__ = ["long_run_ratio", "standardized_metric_residuals", "serial_factors",
           "with_serial_scales"]

FloatArray = NDArray[np.float64]


def long_run_ratio(u: Sequence[float] | FloatArray, lags: int) -> float:
    """h = Bartlett long-run variance of ``u`` (in order, mean taken as 0) over its plain
    variance, floored at 1 (module doc); 1 for fewer than two values or all zero."""
    x = np.asarray(u, dtype=np.float64)
    if lags < 1:
        raise DataError(f"long-run variance: lags must be >= 1, got {lags}")
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise DataError(f"long-run variance: a finite 1-d sequence, got shape {x.shape}")
    plain = float(x @ x)
    if x.size < 2 or plain <= 0.0:
        return 1.0
    total = plain
    for lag in range(1, min(lags, x.size - 1) + 1):
        total += 2.0 * (1.0 - lag / (lags + 1.0)) * float(x[lag:] @ x[:-lag])
    return max(1.0, total / plain)


def standardized_metric_residuals(model: JointModel, gains: Sequence[Sequence[float]],
                                  thetas: Sequence[FloatArray], covs: Sequence[FloatArray],
                                  inflation: Sequence[float] | FloatArray, metric_set: str
                                  ) -> FloatArray:
    """(N, m) u_i = sqrt(w_i) c_j' r_i / sqrt(c_j' f_i P_i c_j) of every maneuver (rows, in the
    order given) and metric of ``metric_set`` (module doc); ``covs`` before inflation."""
    f = np.asarray(inflation, dtype=np.float64)
    if f.shape != (len(covs),) or not np.all(np.isfinite(f)) or not np.all(f > 0.0):
        raise DataError(f"serial factors: {len(covs)} maneuvers, inflation {f.shape} "
                        "(finite, > 0)")
    grad = metric_jacobian(model.theta0, metric_set)
    beta = np.concatenate([model.theta0, model.slopes.reshape(-1)])
    rows = []
    for k, th, c, fi in zip(gains, thetas, covs, f, strict=True):
        r = np.asarray(th, dtype=np.float64) - model.regressor(k) @ beta
        v = fi * np.einsum("jp,pq,jq->j", grad, np.asarray(c, dtype=np.float64), grad)
        rows.append((grad @ r) / np.sqrt(v * fi))
    return np.asarray(rows, dtype=np.float64)


def serial_factors(model: JointModel, gains: Sequence[Sequence[float]],
                   thetas: Sequence[FloatArray], covs: Sequence[FloatArray],
                   inflation: Sequence[float] | FloatArray, metric_set: str,
                   lags: int) -> FloatArray:
    """(m,) h_j >= 1 of every metric of ``metric_set`` (module doc), the maneuvers in flight
    order."""
    u = standardized_metric_residuals(model, gains, thetas, covs, inflation, metric_set)
    return np.asarray([long_run_ratio(col, lags) for col in u.T], dtype=np.float64)


def with_serial_scales(model: JointModel, gains: Sequence[Sequence[float]],
                       thetas: Sequence[FloatArray], covs: Sequence[FloatArray],
                       inflation: Sequence[float] | FloatArray, metric_set: str,
                       lags: int) -> JointModel:
    """``model`` with its ``metric_scale`` (1 when it has none) multiplied by h_j."""
    h = serial_factors(model, gains, thetas, covs, inflation, metric_set, lags)
    base = np.ones_like(h) if model.metric_scale is None else model.metric_scale
    return replace(model, metric_scale=np.asarray(base * h, dtype=np.float64))
