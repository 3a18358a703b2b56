"""Pooling the maneuvers near the flown gains through the loop's structure (issue 14).

Theory of operation
-------------------
The joint model (:mod:`groundtune.core.joint`) learns d theta / d k from the data alone; with
three maneuvers in two gains it has no residual dof and its value at the latest gains is that
maneuver's own estimate, so a maneuver flown a little away from it adds nothing there. But how
the metrics move with the gains is largely known from the loop's structure: the identified
closed-loop model ``A(k0), b`` at the latest gains ``k0`` with the scenario's feedback terms
(``delta += sign_i k_i x_i``) gives the open-loop airframe, and the loop at other gains, with the
identified delay in the feedback path (:func:`groundtune.core.delayed_placement.delayed_metrics`),
predicts

    d_i = gamma_struct(k0) - gamma_struct(k_i)

the change of the metrics from maneuver i's gains to the latest. Maneuver i's estimate moved to
the latest gains is ``gamma_i + d_i``, with covariance ``R_i + diag((width * d_i)^2)``: the
structural prediction of the change is taken to err by ``width`` of itself per metric (an
honest width is measured, e.g. ``bench/structural_width.py`` on the SITL; far maneuvers, whose
change is large, then weigh nothing). The pooled estimate at the latest gains is the
generalised least-squares mean of the moved estimates. Its ``support`` is the sum over the
maneuvers of the share of their information that survives the move (geometric mean over the
metrics of ``R_i / (R_i + (width d_i)^2)``; the latest maneuver counts 1), and ``consistency``
the largest Mahalanobis distance squared of a moved estimate from the latest maneuver's own
(a structure that misleads shows there). When the moved estimates scatter more than their
covariances say (e.g. an identifier's sensor-noise covariance over a decimated radio link), a
variance factor s^2 >= 1 from that scatter, with the strategy's ``scale_prior_dof`` weight on
the reported scale as in the joint fit, widens the pool and the consistency test.

Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.delayed_placement import delayed_metrics
from groundtune.core.gauss_newton import central_jacobian
from groundtune.core.placement import FeedbackTerm, LinearModel
from groundtune.core.tuner_types import MetricEstimate
from groundtune.errors import IdentificationError

__all__ = ["StructuralPool", "structural_changes", "structural_jacobian", "pool_structural"]

FloatArray = NDArray[np.float64]

#: Metric names the structural prediction gives, in its order.
STRUCTURAL_METRICS: tuple[str, ...] = ("zeta", "omega_n_rad_s")


@dataclass(frozen=True)
class StructuralPool:
    """The estimate at the latest gains pooled through the structure.

    Attributes
    ----------
    gains : the latest gains (where the pool is).
    metrics : the pooled (zeta, omega_n) with its covariance.
    support : maneuvers' worth of information at ``gains`` (the latest counts 1).
    consistency : largest Mahalanobis distance squared of a moved estimate from the latest's
        (in the covariances scaled by ``scale``).
    scale : variance factor s^2 >= 1 applied to the pooled covariance (1: the estimates
        scatter no more than their covariances say).
    prediction : what predicted the changes: ``"poles"`` (the delayed loop's slow poles) or
        ``"measured"`` (the measured response re-closed), as the strategy records it.
    """

    gains: tuple[float, ...]
    metrics: MetricEstimate
    support: float
    consistency: float
    scale: float = 1.0
    prediction: str = "poles"


def structural_changes(model: LinearModel, terms: Sequence[FeedbackTerm],
                       latest: Sequence[float], others: Sequence[Sequence[float]],
                       delay_s: float) -> FloatArray:
    """``gamma_struct(latest) - gamma_struct(k_i)`` (N, 2) on the latest maneuver's model.

    Raises
    ------
    IdentificationError
        If the structural loop has no short period at one of the gain sets.
    """
    at_latest = delayed_metrics(model, terms, latest, latest, delay_s)
    return np.array([at_latest - delayed_metrics(model, terms, latest, k, delay_s)
                     for k in others], dtype=np.float64).reshape(len(others), 2)


def structural_jacobian(model: LinearModel, terms: Sequence[FeedbackTerm],
                        gains: Sequence[float], delay_s: float) -> FloatArray:
    """d (zeta, omega_n) / d k (2, n) of the delayed loop at ``gains`` (central differences).

    Raises
    ------
    IdentificationError
        If the structural loop has no short period near ``gains``.
    """
    k0 = np.asarray(gains, dtype=np.float64)
    return central_jacobian(lambda k: delayed_metrics(model, terms, k0, k, delay_s), k0)


def pool_structural(latest: MetricEstimate, others: Sequence[MetricEstimate],
                    changes: FloatArray, width: float, gains: Sequence[float],
                    scale_prior_dof: float = math.inf) -> StructuralPool:
    """Pool ``latest`` with ``others`` moved by ``changes`` (module doc).

    Parameters
    ----------
    latest : the latest maneuver's (zeta, omega_n) estimate.
    others : the earlier maneuvers' estimates, same metrics.
    changes : (len(others), 2) structural change from each to the latest gains.
    width : relative error of a structural change (> 0).
    gains : the latest gains (recorded in the result).
    scale_prior_dof : nu_0 of the variance factor (``inf``: the covariances as reported).
    """
    if not width > 0.0:
        raise IdentificationError(f"structural width must be > 0, got {width!r}")
    covs = [np.asarray(latest.cov, dtype=np.float64)]
    values = [np.asarray(latest.values, dtype=np.float64)]
    shares = [1.0]
    for est, d in zip(others, np.asarray(changes, dtype=np.float64), strict=True):
        r = np.asarray(est.cov, dtype=np.float64)
        extra = (width * d) ** 2
        covs.append(r + np.diag(extra))
        values.append(np.asarray(est.values, dtype=np.float64) + d)
        kept = np.diag(r) / (np.diag(r) + extra)
        shares.append(float(np.exp(np.mean(np.log(np.maximum(kept, 1e-300))))))
    infos = [np.asarray(np.linalg.inv(c), dtype=np.float64) for c in covs]
    cov = np.asarray(np.linalg.inv(np.sum(infos, axis=0)), dtype=np.float64)
    mean = cov @ np.sum([i @ v for i, v in zip(infos, values, strict=True)], axis=0)
    scale = _variance_factor(values, infos, shares, mean, cov, scale_prior_dof)
    worst = 0.0
    for c, v in zip(covs[1:], values[1:], strict=True):
        diff = v - values[0]
        worst = max(worst, float(diff @ np.linalg.solve(scale * (c + covs[0]), diff)))
    if not (np.all(np.isfinite(mean)) and math.isfinite(worst)):
        raise IdentificationError("structural pool is not finite")
    cov = scale * cov
    return StructuralPool(tuple(float(g) for g in gains),
                          MetricEstimate(latest.names, mean, 0.5 * (cov + cov.T)),
                          float(sum(shares)), worst, scale)


def _variance_factor(values: Sequence[FloatArray], infos: Sequence[FloatArray],
                     shares: Sequence[float], mean: FloatArray, cov: FloatArray,
                     prior_dof: float) -> float:
    """s^2 >= 1 from the scatter of the moved estimates about the pool, each maneuver's share
    of it weighted by how much of it the move kept (as the joint fit's variance factor):
    ``(nu_0 + sum_i w_i r_i' W_i r_i) / (nu_0 + sum_i w_i (m - tr(W_i cov)))``."""
    if math.isinf(prior_dof):
        return 1.0
    chi2, expected = 0.0, 0.0
    for v, w_inv, share in zip(values, infos, shares, strict=True):
        r = v - mean
        chi2 += share * float(r @ w_inv @ r)
        expected += share * (mean.size - float(np.trace(w_inv @ cov)))
    if prior_dof + max(expected, 0.0) <= 1e-9:
        return 1.0
    return max(1.0, (prior_dof + chi2) / (prior_dof + max(expected, 0.0)))
