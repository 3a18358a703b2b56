"""Closed-loop metrics gamma(theta) of the short-period LOES and their covariance R.

Metric sets (selected by name, each a smooth map of theta = [L_alpha, L_q, L_eta, M_alpha, M_q,
M_eta] through A = [[L_alpha, L_q], [M_alpha, M_q]]):

``"zeta_wn"`` (default)
    ``omega_n = sqrt(det A)``, ``zeta = -tr A / (2 sqrt(det A))`` [-, rad/s]. The same values as
    the eigenvalue route for complex poles, and smooth through ``zeta = 1`` (real poles), which
    the unscented transform needs. Requires ``det A > 0``.
``"pole"``
    ``[Re, Im]`` of the upper pole [rad/s]: ``Re = tr A / 2`` (for real poles, their mean),
    ``Im = sqrt(max(det A - (tr A)^2 / 4, 0))``.
``"attitude_es"``
    ``[zeta, omega_n]`` of the pitch-attitude command response's denominator
    ``s^2 + a1 s + a0`` (parameters of ``core.attitude_es``, not of the short-period LOES).
``"settling_overshoot"``
    The 2 % settling time ``4 / (zeta omega_n) = -8 / tr A`` [s] and the step overshoot
    ``exp(-pi zeta / sqrt(1 - zeta^2))`` (0 for ``zeta >= 1``) [-] of the standard second-order
    response with that ``zeta, omega_n``. Requires ``tr A < 0``.

R = cov(gamma) comes from cov(theta) by the scaled unscented transform (Julier 2002; Wan & van
der Merwe 2000), implemented here: for n parameters, ``lambda = alpha^2 (n + kappa) - n``,
sigma points ``mu`` and ``mu +- [sqrt((n + lambda) P)]_i`` (symmetric matrix square root, so a
singular or zero P is fine), weights ``Wm0 = lambda / (n + lambda)``,
``Wc0 = Wm0 + 1 - alpha^2 + beta``, ``Wm_i = Wc_i = 1 / (2 (n + lambda))``. Defaults alpha = 1,
beta = 2 (optimal for a Gaussian prior), kappa = 0: then ``lambda = 0``, the points sit at
``+-sqrt(n)`` sigma along the principal axes, ``Wm0 = 0``, ``Wc0 = 2`` and ``W_i = 1 / (2n)``.
The UT is exact (mean and covariance) for linear maps. If a sigma point falls where the metric
is undefined (``det A <= 0``, a large uncertainty), :func:`estimate_metrics` retries with
``alpha = 1e-3`` (points at +-sqrt(n) 1e-3 sigma: the linearised covariance) and says so in
``MetricsEstimate.ut_alpha``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import IdentificationError

__all__ = [
    "METRIC_SETS",
    "FALLBACK_ALPHA",
    "MetricsEstimate",
    "UnscentedResult",
    "metric_function",
    "metric_names",
    "unscented_transform",
    "estimate_metrics",
    "zeta_omega_n",
    "step_overshoot",
    "zeta_omega_n_of_denominator",
]

FloatArray = NDArray[np.float64]
FALLBACK_ALPHA = 1e-3  # UT spread used when the requested one leaves the metrics' domain
MetricMap = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class MetricsEstimate:
    """Metrics gamma of an identified model with their covariance.

    Attributes
    ----------
    names : metric names (e.g. ``("zeta", "omega_n_rad_s")``).
    values : gamma(theta-hat).
    cov : R, covariance of gamma from the unscented transform.
    set_name : the metric set (a key of :data:`METRIC_SETS`).
    ut_mean : the unscented-transform mean of gamma (differs from ``values`` by the curvature).
    ut_alpha : the UT spread actually used: the requested one, or ``FALLBACK_ALPHA`` when a
        sigma point at the requested spread fell where the metrics are undefined (e.g.
        ``det A <= 0``); then R is essentially the linearised (delta-method) covariance.
    """

    names: tuple[str, ...]
    values: FloatArray
    cov: FloatArray
    set_name: str
    ut_mean: FloatArray
    ut_alpha: float = 1.0


@dataclass(frozen=True)
class UnscentedResult:
    """Mean and covariance of f(x) for x ~ (mean, cov), from sigma points."""

    mean: FloatArray
    cov: FloatArray


def _trace_det(theta: FloatArray) -> tuple[float, float]:
    tr = float(theta[0] + theta[4])
    det = float(theta[0] * theta[4] - theta[1] * theta[3])
    return tr, det


def zeta_omega_n(theta: FloatArray) -> FloatArray:
    """``[zeta, omega_n]`` from det/trace of A; raises if ``det A <= 0``."""
    tr, det = _trace_det(theta)
    if not det > 0.0:
        raise IdentificationError(
            f"det A = {det:.6g} <= 0: the short period is not a stable/oscillatory pair "
            "(zeta, omega_n undefined)"
        )
    wn = np.sqrt(det)
    return np.array([-tr / (2.0 * wn), wn], dtype=np.float64)


def _pole(theta: FloatArray) -> FloatArray:
    tr, det = _trace_det(theta)
    return np.array([0.5 * tr, np.sqrt(max(det - 0.25 * tr * tr, 0.0))], dtype=np.float64)


def step_overshoot(zeta: float) -> float:
    """Step overshoot exp(-pi zeta / sqrt(1 - zeta^2)) of the standard second-order response
    (0 for zeta >= 1) [-]."""
    return float(np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2))) if zeta < 1.0 else 0.0


def _settling_overshoot(theta: FloatArray) -> FloatArray:
    tr, _ = _trace_det(theta)
    if not tr < 0.0:
        raise IdentificationError(f"tr A = {tr:.6g} >= 0: settling time undefined (unstable)")
    zeta = float(zeta_omega_n(theta)[0])
    return np.array([-8.0 / tr, step_overshoot(zeta)], dtype=np.float64)


def zeta_omega_n_of_denominator(theta: FloatArray) -> FloatArray:
    """``[zeta, omega_n]`` of ``s^2 + theta[0] s + theta[1]`` (the ``attitude_es`` set, whose
    parameters begin with ``a1 = 2 zeta omega_n, a0 = omega_n^2``; ``core.attitude_es``)."""
    a1, a0 = float(theta[0]), float(theta[1])
    if not a0 > 0.0:
        raise IdentificationError(f"a0 = omega_n^2 = {a0:.6g} <= 0: no oscillatory pair")
    wn = float(np.sqrt(a0))
    return np.array([a1 / (2.0 * wn), wn], dtype=np.float64)


METRIC_SETS: dict[str, tuple[tuple[str, ...], MetricMap]] = {
    "zeta_wn": (("zeta", "omega_n_rad_s"), zeta_omega_n),
    "pole": (("pole_real_rad_s", "pole_imag_rad_s"), _pole),
    "settling_overshoot": (("settling_time_s", "overshoot"), _settling_overshoot),
    "attitude_es": (("zeta", "omega_n_rad_s"), zeta_omega_n_of_denominator),
}


def _lookup(set_name: str) -> tuple[tuple[str, ...], MetricMap]:
    try:
        return METRIC_SETS[set_name]
    except KeyError:
        raise IdentificationError(
            f"unknown metric set {set_name!r}; valid: {', '.join(METRIC_SETS)}"
        ) from None


def metric_function(set_name: str) -> MetricMap:
    """The map theta -> gamma of a metric set."""
    return _lookup(set_name)[1]


def metric_names(set_name: str) -> tuple[str, ...]:
    """The names of the metrics of a set."""
    return _lookup(set_name)[0]


def unscented_transform(
    func: MetricMap,
    mean: FloatArray,
    cov: FloatArray,
    *,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
) -> UnscentedResult:
    """Scaled unscented transform of ``func`` for ``x ~ (mean, cov)`` (see module doc).

    Parameters
    ----------
    func : map of an (n,) vector to an (m,) vector.
    mean : (n,) mean of x.
    cov : (n, n) symmetric positive semi-definite covariance of x.
    alpha, beta, kappa : spread, prior-distribution and secondary scaling parameters.

    Returns
    -------
    UnscentedResult
        Mean (m,) and covariance (m, m) of func(x).
    """
    mu = np.asarray(mean, dtype=np.float64)
    n = mu.size
    lam = alpha**2 * (n + kappa) - n
    if not n + lam > 0.0:
        raise IdentificationError(f"unscented transform needs n + lambda > 0, got {n + lam!r}")
    root = _symmetric_sqrt((n + lam) * np.asarray(cov, dtype=np.float64))
    points = np.vstack([mu, mu + root.T, mu - root.T])  # rows: sigma points
    values = np.array([func(p) for p in points], dtype=np.float64)
    wm = np.full(2 * n + 1, 1.0 / (2.0 * (n + lam)))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    y_mean = wm @ values
    dev = values - y_mean
    y_cov = (wc[:, None] * dev).T @ dev
    return UnscentedResult(mean=y_mean, cov=0.5 * (y_cov + y_cov.T))


def estimate_metrics(
    theta: FloatArray, cov: FloatArray, set_name: str = "zeta_wn", **ut_params: float
) -> MetricsEstimate:
    """gamma(theta) and R = cov(gamma) by the unscented transform.

    Parameters
    ----------
    theta : (6,) LOES parameters.
    cov : (6, 6) their covariance.
    set_name : a key of :data:`METRIC_SETS`.
    ut_params : ``alpha``, ``beta``, ``kappa`` of :func:`unscented_transform`.
    """
    names, func = _lookup(set_name)
    values = func(np.asarray(theta, dtype=np.float64))
    params = {"alpha": 1.0, "beta": 2.0, "kappa": 0.0, **ut_params}
    try:
        ut = unscented_transform(func, theta, cov, **params)
    except IdentificationError:
        # a sigma point crossed the metrics' domain: fall back to points hugging the mean
        params["alpha"] = FALLBACK_ALPHA
        ut = unscented_transform(func, theta, cov, **params)
    return MetricsEstimate(
        names=names,
        values=values,
        cov=ut.cov,
        set_name=set_name,
        ut_mean=ut.mean,
        ut_alpha=params["alpha"],
    )


def _symmetric_sqrt(p: FloatArray) -> FloatArray:
    """Symmetric square root S (S S^T = P) of a PSD matrix; tiny negative eigenvalues -> 0."""
    sym = 0.5 * (p + p.T)
    eigval, eigvec = np.linalg.eigh(sym)
    scale = max(float(np.max(np.abs(eigval))), 1e-300)
    if np.min(eigval) < -1e-9 * scale:
        raise IdentificationError(
            f"covariance is not positive semi-definite (eigenvalue {np.min(eigval):.3g})"
        )
    return np.asarray((eigvec * np.sqrt(np.clip(eigval, 0.0, None))) @ eigvec.T, dtype=np.float64)
