"""Complex equation-error least squares in the frequency domain.

Model: ``z = X theta + e`` with complex ``z`` (M,), ``X`` (M, p) at M frequencies and a real
parameter vector ``theta`` (p,). The estimate minimises ``sum_k |z_k - X_k theta|^2``:

    theta = [Re(X^H X)]^{-1} Re(X^H z),

computed stably by real least squares on the stacked system ``[Re X; Im X] theta = [Re z; Im z]``.

Covariance, conventional
    ``cov = s2 [Re(X^H X)]^{-1}`` with ``s2 = sum_k |r_k|^2 / (2M - p)``.
    **Degrees of freedom**: each complex frequency point carries two real observations whose
    noise is circular (independent real and imaginary parts of equal variance) at ``omega != 0``,
    so ``2M - p``. On a grid of harmonics of ``1/T`` the bins are independent and this convention
    gives standard errors whose Monte Carlo ratio to the true scatter is about 1 (SIDPAC's
    ``s2 / (M - p)`` makes them about sqrt(2) too large). On grids finer than ``1/T`` the bins
    are correlated and the conventional value is optimistic; use the coloured option there.

Covariance, coloured residuals (``coloured=True``)
    A sandwich ``cov = M^{-1} S M^{-1}`` with ``M = Re(X^H X)`` and
    ``S = 1/2 Re(sum_{i,j} w_{|i-j|} g_i g_j^H)``, ``g_i = conj(X_i) r_i / (1 - h_i)`` (the HC3
    leverage adjustment, ``h_i = 1/2 X_i M^{-1} X_i^H``, sum 2 h_i = p; it corrects the small-sample
    optimism of the plain sandwich, which the Monte Carlo showed at M ~ 20 bins), with
    Bartlett weights ``w_l = 1 - l / (L + 1)`` over ``L`` neighbouring bins (``L = 0`` for 1/T
    harmonics: heteroscedasticity-consistent, for residual power that varies with frequency, as
    coloured time-domain residuals give; ``L ~ 2 / (T df)`` for a finer grid, whose neighbours are
    correlated). It reduces to the conventional value for white residuals.

Errors in variables (``bias_compensated_least_squares``)
    When the regressors carry measurement noise of known per-bin power (``E[N^H N]`` summed
    over the bins: ``noise_xx``, p x p; its correlation with the noise in ``z``: ``noise_xz``, p),
    least squares is biased towards zero. The bias-compensated estimate is
    ``theta = [Re(X^H X) - noise_xx]^{-1} [Re(X^H z) - noise_xz]`` with
    ``cov = s2 [Re(X^H X) - noise_xx]^{-1}``, ``s2`` from its residuals as above (they contain
    the regressor noise, which is what scatters the estimate).

Two regressions on the same ``X`` (the two LOES equations) have the cross-covariance
``c12 [Re(X^H X)]^{-1}`` with ``c12 = Re(sum_k r1_k conj(r2_k)) / (2M - p)``
(:func:`cross_covariance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import IdentificationError

__all__ = [
    "RegressionResult",
    "complex_least_squares",
    "cross_covariance",
    "sandwich_covariance",
    "bias_compensated_least_squares",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_COND_LIMIT = 1e12  # condition number of the (column-scaled) information matrix accepted


@dataclass(frozen=True)
class RegressionResult:
    """Result of one complex least-squares fit.

    Attributes
    ----------
    theta : (p,) estimate.
    cov : (p, p) covariance of ``theta`` (conventional or coloured, see ``coloured``).
    cov_conventional : (p, p) ``s2 [Re(X^H X)]^{-1}``.
    s2 : residual variance per real observation, ``sum |r|^2 / (2M - p)``.
    residuals : (M,) complex residuals ``z - X theta``.
    info_inverse : (p, p) ``[Re(X^H X)]^{-1}``.
    dof : ``2M - p``.
    coloured : whether ``cov`` is the coloured-residual sandwich.
    r_squared : ``1 - sum |r|^2 / sum |z|^2``.
    """

    theta: FloatArray
    cov: FloatArray
    cov_conventional: FloatArray
    s2: float
    residuals: ComplexArray
    info_inverse: FloatArray
    dof: int
    coloured: bool
    r_squared: float


def complex_least_squares(
    x: ComplexArray, z: ComplexArray, *, coloured: bool = False, bandwidth: int = 0
) -> RegressionResult:
    """Equation-error least squares with a real parameter vector.

    Parameters
    ----------
    x : (M, p) complex regressors.
    z : (M,) complex dependent variable.
    coloured : return the coloured-residual sandwich covariance as ``cov``.
    bandwidth : L, neighbouring bins correlated with each bin (0 for 1/T harmonics).

    Returns
    -------
    RegressionResult

    Raises
    ------
    IdentificationError
        If there are fewer real observations than parameters + 1 or ``Re(X^H X)`` is singular.
    """
    xm = np.asarray(x, dtype=np.complex128)
    zv = np.asarray(z, dtype=np.complex128)
    m, p = xm.shape
    if zv.shape != (m,) or 2 * m <= p:
        raise IdentificationError(
            f"need z of shape ({m},) and 2M > p; got z {zv.shape}, M={m}, p={p}"
        )
    info_inv = _information_inverse(xm)
    theta = _stacked_solve(xm, zv)
    return _result(xm, zv, theta, info_inv, coloured, bandwidth)


def _result(xm: ComplexArray, zv: ComplexArray, theta: FloatArray, info_inv: FloatArray,
            coloured: bool, bandwidth: int) -> RegressionResult:
    """Residuals, σ² on 2M − p degrees of freedom, covariances and R² of a fitted θ."""
    m, p = xm.shape
    resid = zv - xm @ theta
    dof = 2 * m - p
    s2 = float(np.sum(np.abs(resid) ** 2) / dof)
    cov_conv = s2 * info_inv
    cov = _sandwich(xm, resid, info_inv, bandwidth, m, p) if coloured else cov_conv
    z_power = float(np.sum(np.abs(zv) ** 2))
    r2 = 1.0 - float(np.sum(np.abs(resid) ** 2)) / z_power if z_power > 0.0 else 0.0
    return RegressionResult(
        theta=np.asarray(theta, dtype=np.float64),
        cov=_symmetric(cov),
        cov_conventional=_symmetric(cov_conv),
        s2=s2,
        residuals=np.asarray(resid, dtype=np.complex128),
        info_inverse=_symmetric(info_inv),
        dof=dof,
        coloured=coloured,
        r_squared=r2,
    )


def bias_compensated_least_squares(
    x: ComplexArray,
    z: ComplexArray,
    noise_xx: FloatArray,
    noise_xz: FloatArray,
    *,
    coloured: bool = False,
    bandwidth: int = 0,
) -> RegressionResult:
    """Least squares corrected for noise in the regressors (see the module docstring).

    Parameters
    ----------
    x, z : regressors (M, p) and dependent variable (M,).
    noise_xx : (p, p) summed noise power of the regressors, ``sum_k E[n_k n_k^H]`` (real part).
    noise_xz : (p,) summed cross power of the regressor noise with the noise in ``z``.
    coloured, bandwidth : as in :func:`complex_least_squares`.
    """
    xm = np.asarray(x, dtype=np.complex128)
    zv = np.asarray(z, dtype=np.complex128)
    m, p = xm.shape
    if zv.shape != (m,) or 2 * m <= p:
        raise IdentificationError(f"need z of shape ({m},) and 2M > p; got z {zv.shape}")
    info = np.real(xm.conj().T @ xm) - np.asarray(noise_xx, dtype=np.float64)
    info_inv = _inverse_checked(info)
    theta = info_inv @ (np.real(xm.conj().T @ zv) - np.asarray(noise_xz, dtype=np.float64))
    return _result(xm, zv, theta, info_inv, coloured, bandwidth)


def cross_covariance(first: RegressionResult, second: RegressionResult) -> FloatArray:
    """Cross-covariance of two fits on the same regressors, ``c12 [Re(X^H X)]^{-1}``."""
    if first.residuals.shape != second.residuals.shape:
        raise IdentificationError("cross-covariance needs two fits on the same frequency grid")
    c12 = float(np.real(np.sum(first.residuals * np.conj(second.residuals)))) / first.dof
    return np.asarray(c12 * first.info_inverse, dtype=np.float64)


def _information_inverse(xm: ComplexArray) -> FloatArray:
    """``[Re(X^H X)]^{-1}`` via column scaling; raises if it is numerically singular."""
    return _inverse_checked(np.real(xm.conj().T @ xm))


def _inverse_checked(info: FloatArray) -> FloatArray:
    """Inverse of a symmetric information matrix via column scaling; raises if singular."""
    diag = np.diag(info)
    if np.any(~(diag > 0.0)) or not np.all(np.isfinite(diag)):
        bad = [int(i) for i in np.nonzero(~(diag > 0.0))[0]]
        raise IdentificationError(f"regressor columns {bad} are zero or not finite")
    scale = np.sqrt(diag)
    scaled = info / np.outer(scale, scale)
    cond = float(np.linalg.cond(scaled))
    if not cond < _COND_LIMIT:
        raise IdentificationError(
            f"regressors are collinear (condition number {cond:.3g} >= {_COND_LIMIT:.0e}); "
            "the excitation does not separate the parameters"
        )
    return np.asarray(np.linalg.inv(scaled) / np.outer(scale, scale), dtype=np.float64)


def _stacked_solve(xm: ComplexArray, zv: ComplexArray) -> FloatArray:
    """Real least squares on ``[Re X; Im X] theta = [Re z; Im z]`` (column-scaled)."""
    a = np.vstack([xm.real, xm.imag])
    b = np.concatenate([zv.real, zv.imag])
    scale = np.linalg.norm(a, axis=0)
    solution = np.linalg.lstsq(a / scale, b, rcond=None)[0]
    return np.asarray(solution / scale, dtype=np.float64)


def _sandwich(
    xm: ComplexArray, resid: ComplexArray, info_inv: FloatArray, bandwidth: int, m: int, p: int
) -> FloatArray:
    """Coloured-residual covariance ``M^{-1} S M^{-1}`` of one fit (see module doc)."""
    return sandwich_covariance(xm, resid[:, None], info_inv, bandwidth)


def sandwich_covariance(
    x: ComplexArray, residuals: ComplexArray, info_inverse: FloatArray, bandwidth: int = 0
) -> FloatArray:
    """Coloured-residual covariance of k fits on the same regressors, stacked.

    Parameters
    ----------
    x : (M, p) regressors.
    residuals : (M, k) residuals of the k fits.
    info_inverse : (p, p) ``[Re(X^H X)]^{-1}``.
    bandwidth : L, correlated neighbouring bins (Bartlett weights).

    Returns
    -------
    ndarray
        (k p, k p) covariance of the stacked estimates ``[theta_1, ..., theta_k]``.
    """
    m, p = x.shape
    k = residuals.shape[1]
    leverage = 0.5 * np.real(np.einsum("ij,jk,ik->i", x, info_inverse, x.conj()))
    adjusted = residuals / (1.0 - np.clip(leverage, 0.0, 0.99))[:, None]  # HC3
    g = np.concatenate([np.conj(x) * adjusted[:, [i]] for i in range(k)], axis=1)  # (M, kp)
    middle = np.real(g.T @ g.conj())
    for lag in range(1, min(bandwidth, m - 1) + 1):
        weight = 1.0 - lag / (bandwidth + 1.0)
        cross = np.real(g[:-lag].T @ g[lag:].conj())
        middle = middle + weight * (cross + cross.T)
    middle = 0.5 * middle
    bread = np.kron(np.eye(k), info_inverse)
    return _symmetric(np.asarray(bread @ middle @ bread, dtype=np.float64))


def _symmetric(a: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (a + a.T), dtype=np.float64)
