"""Closed-loop prediction and pole placement on an identified linear model.

This is the only module of groundtune that reasons about how the gains enter the loop, and
it does so from *data*: each gain is described by a :class:`FeedbackTerm` (which state of the
identified model it multiplies and with which sign), taken from the scenario. The control law
assumed is single-input linear state feedback added to the pilot input,

    delta = eta + sum_i sign_i * k_i * x[state_i]

so the paper's SAS ``delta = eta - k_alpha*alpha - k_q*q`` is two terms with sign -1 on the
states ``alpha`` (index 0) and ``q`` (index 1) of the short-period LOES. No airframe or
controller code lives here.

With an identified closed-loop model ``A_cl(k0), B`` flown at gains ``k0`` the loop at other
gains is predicted as ``A_cl(k) = A_cl(k0) + B (F(k) - F(k0))``, where ``F(k)`` is the feedback
row. For a single input the characteristic polynomial of ``A_cl(k)`` is affine in ``k``
(matrix determinant lemma), so placing the poles is a linear least-squares problem, exact when
there are as many gains as polynomial coefficients.

Metrics predicted from a 2x2 model use ``omega_n = sqrt(det A)`` and
``zeta = -trace(A) / (2 omega_n)``, smooth through ``zeta = 1``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import IdentificationError

__all__ = [
    "FeedbackTerm",
    "LinearModel",
    "PredictedLoop",
    "feedback_row",
    "predict_loop",
    "predicted_metrics",
    "predicted_sensitivity",
    "place_gains",
    "open_loop_model",
    "SHORT_PERIOD_METRICS",
]

FloatArray = NDArray[np.float64]

#: Metric names this module can predict from a 2x2 model (``core.metrics`` "zeta_wn" set).
SHORT_PERIOD_METRICS: tuple[str, ...] = ("zeta", "omega_n_rad_s")


@dataclass(frozen=True)
class FeedbackTerm:
    """How one gain enters the loop: ``delta += sign * k * x[state_index]``.

    Attributes
    ----------
    state_index : index of the fed-back state in the identified model (0 = alpha, 1 = q for
        the short-period LOES).
    sign : +1 or -1 (-1 for the paper's SAS).
    """

    state_index: int
    sign: float = -1.0

    def __post_init__(self) -> None:
        if self.state_index < 0:
            raise ValueError(f"state_index must be >= 0, got {self.state_index!r}")
        if self.sign not in (-1.0, 1.0):
            raise ValueError(f"sign must be +1 or -1, got {self.sign!r}")


@dataclass(frozen=True)
class LinearModel:
    """An identified linear model ``x' = A x + b u`` (closed loop at the gains flown).

    Attributes
    ----------
    a_matrix : (n, n) state matrix [1/s].
    b_matrix : (n,) input vector for the pilot input [units of x' per rad].
    """

    a_matrix: FloatArray
    b_matrix: FloatArray

    def __post_init__(self) -> None:
        a = np.asarray(self.a_matrix, dtype=np.float64)
        b = np.asarray(self.b_matrix, dtype=np.float64)
        if b.ndim == 2:
            b = b[:, 0]
        if a.ndim != 2 or a.shape[0] != a.shape[1] or b.shape != (a.shape[0],):
            raise ValueError(f"need A (n, n) and b (n,), got A {a.shape} and b {b.shape}")
        object.__setattr__(self, "a_matrix", a)
        object.__setattr__(self, "b_matrix", b)


@dataclass(frozen=True)
class PredictedLoop:
    """A predicted closed loop.

    Attributes
    ----------
    a_matrix : (n, n) predicted closed-loop state matrix [1/s].
    poles : (n,) its eigenvalues [rad/s].
    metrics : values of the requested metrics (NaN where not predictable).
    """

    a_matrix: FloatArray
    poles: NDArray[np.complex128]
    metrics: FloatArray

    @property
    def stable(self) -> bool:
        """True when every pole has a negative real part."""
        return bool(np.all(np.real(self.poles) < 0.0))


def feedback_row(
    terms: Sequence[FeedbackTerm], gains: Sequence[float] | FloatArray, n_states: int
) -> FloatArray:
    """Feedback row ``F(k)`` with ``delta = eta + F(k) x``.

    Parameters
    ----------
    terms : one :class:`FeedbackTerm` per gain.
    gains : gain values, same order.
    n_states : number of model states.
    """
    if len(terms) != len(gains):
        raise ValueError(f"{len(terms)} feedback terms for {len(gains)} gains")
    row = np.zeros(n_states)
    for term, k in zip(terms, gains, strict=True):
        if term.state_index >= n_states:
            raise ValueError(f"feedback state index {term.state_index} >= model order {n_states}")
        row[term.state_index] += term.sign * float(k)
    return row


def predict_loop(
    model: LinearModel,
    terms: Sequence[FeedbackTerm],
    gains_flown: Sequence[float] | FloatArray,
    gains_new: Sequence[float] | FloatArray,
    metric_names: Sequence[str] = SHORT_PERIOD_METRICS,
) -> PredictedLoop:
    """Predict the closed loop at ``gains_new`` from a model identified at ``gains_flown``."""
    n = model.a_matrix.shape[0]
    delta_f = feedback_row(terms, gains_new, n) - feedback_row(terms, gains_flown, n)
    a_new = model.a_matrix + np.outer(model.b_matrix, delta_f)
    poles = np.linalg.eigvals(a_new).astype(np.complex128)
    return PredictedLoop(a_new, poles, predicted_metrics(a_new, metric_names))


def predicted_metrics(a_matrix: FloatArray, metric_names: Sequence[str]) -> FloatArray:
    """Metrics of a 2x2 model from det/trace; NaN for names not in SHORT_PERIOD_METRICS."""
    out = np.full(len(metric_names), np.nan)
    if a_matrix.shape != (2, 2):
        return out
    det = float(np.linalg.det(a_matrix))
    omega_n = math.sqrt(det) if det > 0.0 else math.nan
    zeta = -float(np.trace(a_matrix)) / (2.0 * omega_n) if det > 0.0 else math.nan
    values = {"zeta": zeta, "omega_n": omega_n, "omega_n_rad_s": omega_n}
    for i, name in enumerate(metric_names):
        out[i] = values.get(name, math.nan)
    return out


def predicted_sensitivity(
    model: LinearModel,
    terms: Sequence[FeedbackTerm],
    gains: Sequence[float],
    metric_names: Sequence[str],
    rel_step: float = 1e-6,
) -> FloatArray:
    """Model-predicted ``d gamma / d k`` at the gains flown, by central differences.

    Returns an (m, n) array; rows of unpredictable metrics are NaN.
    """
    k0 = np.asarray(gains, dtype=np.float64)
    sens = np.empty((len(metric_names), k0.size))
    for i in range(k0.size):
        h = rel_step * max(1.0, abs(k0[i]))
        kp, km = k0.copy(), k0.copy()
        kp[i] += h
        km[i] -= h
        gp = predict_loop(model, terms, k0, kp, metric_names).metrics
        gm = predict_loop(model, terms, k0, km, metric_names).metrics
        sens[:, i] = (gp - gm) / (2.0 * h)
    return sens


def place_gains(
    model: LinearModel,
    terms: Sequence[FeedbackTerm],
    gains_flown: Sequence[float],
    zeta: float,
    omega_n: float,
) -> FloatArray:
    """Gains that give the predicted 2x2 closed loop the damping ``zeta`` and ``omega_n``.

    Parameters
    ----------
    model : 2x2 model identified at ``gains_flown``.
    terms : one feedback term per gain.
    gains_flown : gains the model was identified at.
    zeta : target damping ratio [-]; omega_n : target natural frequency [rad/s].

    Returns
    -------
    (n_gains,) gains (least squares if not exactly determined).

    Raises
    ------
    IdentificationError
        If the model is not 2x2 or the gains do not move the characteristic polynomial.
    """
    if model.a_matrix.shape != (2, 2):
        raise IdentificationError(f"pole placement needs a 2x2 model, got {model.a_matrix.shape}")
    k0 = np.asarray(gains_flown, dtype=np.float64)
    target = np.array([2.0 * zeta * omega_n, omega_n**2])

    def coeffs(k: FloatArray) -> FloatArray:
        a = predict_loop(model, terms, k0, k).a_matrix
        return np.array([-np.trace(a), np.linalg.det(a)])

    c0 = coeffs(np.zeros_like(k0))
    jac = np.column_stack([coeffs(np.eye(k0.size)[i]) - c0 for i in range(k0.size)])
    if np.linalg.matrix_rank(jac) == 0:
        raise IdentificationError("the gains do not move the closed-loop poles (B = 0?)")
    sol, *_ = np.linalg.lstsq(jac, target - c0, rcond=None)
    return np.asarray(sol, dtype=np.float64)


def open_loop_model(
    model: LinearModel, terms: Sequence[FeedbackTerm], gains_flown: Sequence[float] | FloatArray
) -> LinearModel:
    """The model with the declared feedback removed (the loop at zero gains)."""
    zeros = np.zeros(len(terms))
    return LinearModel(predict_loop(model, terms, gains_flown, zeros).a_matrix, model.b_matrix)
