"""cov(theta) of the equation-error LOES (:mod:`groundtune.core.loes`) from the sensor noise.

It takes the record's spectra and noise as plain numbers (it does not import :mod:`loes`, which
imports it).

Two parts the regression's residuals do not see: the white sensor noise carried through each
equation's error (``covariance = "sensor"``), and the noise of the end values x(0), x(T) in the
derivative end terms of a finite record. Pure numerics: no I/O.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from groundtune.core.regression import RegressionResult

__all__ = ["G0_M_S2", "equation_noise_coefficients", "sensor_covariance", "end_term_covariance"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

G0_M_S2 = 9.80665  # standard gravity [m/s^2], converts a_z from g


class _Spectra(Protocol):
    """What the covariances read of :class:`groundtune.core.loes.LoesSpectra`."""

    @property
    def omega(self) -> FloatArray: ...
    @property
    def v0_m_s(self) -> float: ...
    @property
    def duration_s(self) -> float: ...


class _Noise(Protocol):
    """What they read of :class:`groundtune.core.loes.SensorNoise` (white powers per bin)."""

    @property
    def p_alpha(self) -> float: ...
    @property
    def p_q(self) -> float: ...
    @property
    def p_az(self) -> float: ...


def equation_noise_coefficients(
    omega: FloatArray, theta: FloatArray, alpha_equation: str, g_over_v: float
) -> tuple[dict[str, ComplexArray], dict[str, ComplexArray]]:
    """Per-bin coefficients of each sensor's noise in the alpha- and q-equation errors."""
    jw = 1j * omega
    one = np.ones_like(jw)
    if alpha_equation == "az":
        alpha_eq = {"q": (1.0 - theta[1]) * one, "az": g_over_v * one, "alpha": -theta[0] * one}
    else:
        alpha_eq = {"alpha": jw - theta[0], "q": -theta[1] * one}
    q_eq = {"q": jw - theta[4], "alpha": -theta[3] * one}
    return alpha_eq, q_eq


def sensor_covariance(
    spectra: _Spectra,
    x: ComplexArray,
    info_inv: FloatArray,
    theta: FloatArray,
    alpha_equation: str,
    noise: _Noise,
) -> FloatArray:
    """cov(theta) propagated from white sensor noise alone (no model-structure residual).

    The equation error of each equation is a per-bin combination ``e = sum_s c_s(w) N_s(w)``
    of the sensor noises; with independent circular bins,
    ``cov(theta_a, theta_b) = 1/2 M^-1 Re(sum_k conj(x_k) x_k^T E[e_a conj(e_b)]) M^-1``.
    """
    power = {"alpha": noise.p_alpha, "q": noise.p_q, "az": noise.p_az}
    coeffs = equation_noise_coefficients(
        spectra.omega, theta, alpha_equation, G0_M_S2 / spectra.v0_m_s
    )
    outer = np.conj(x)[:, :, None] * x[:, None, :]  # (M, p, p)
    cov = np.zeros((6, 6))
    for a in range(2):
        for b in range(2):
            shared = [s for s in coeffs[a] if s in coeffs[b]]  # dict order: no hash order
            cross = sum(coeffs[a][s] * np.conj(coeffs[b][s]) * power[s] for s in shared)
            middle = 0.5 * np.real(np.tensordot(cross, outer, axes=(0, 0)))
            cov[3 * a : 3 * a + 3, 3 * b : 3 * b + 3] = info_inv @ middle @ info_inv
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)


def end_term_covariance(
    spectra: _Spectra,
    x: ComplexArray,
    fit_a: RegressionResult,
    alpha_equation: str,
    end_noise_var: tuple[float, float],
) -> FloatArray:
    """cov(theta) from the noise of x(0) and x(T) in the derivative end terms.

    A noise e on the end value x(T) adds ``e exp(-j w T)`` to z in every bin, so theta moves by
    ``e [Re(X^H X)]^{-1} Re(X^H exp(-j w T))``; likewise ``-e [..] Re(X^H 1)`` for x(0).
    """
    info_inv = fit_a.info_inverse
    w = spectra.omega
    gains = [
        info_inv @ np.real(x.conj().T @ np.exp(-1j * w * spectra.duration_s)),
        info_inv @ np.real(x.conj().T @ np.ones_like(w)),
    ]
    block = sum(np.outer(g, g) for g in gains)
    cov = np.zeros((6, 6))
    if alpha_equation == "alpha_dot":
        cov[:3, :3] = end_noise_var[0] * block
    cov[3:, 3:] = end_noise_var[1] * block
    return cov
