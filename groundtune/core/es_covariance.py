"""Covariance of the equivalent-system match (:mod:`.es_match`): noise models and sandwich.

Gauss-Newton sandwich on the weighted residuals of :mod:`.es_problem`:
``cov = H^-1 J^T S J H^-1``, ``H = J^T J``, ``J`` the Jacobian of the projected residuals
in (theta, tau) and ``S`` the residuals' noise covariance (:func:`sandwich`). A bin's output
noise ``N`` is circular with cross-power ``E[N_c conj(N_d)]`` (:func:`noise_cross`); its
relative error ``N_c / (G_c U)`` gives the log-magnitude and phase residuals
(``var(ln |G_hat|) = var(angle) = P_c / (2 |G_c U|^2)`` on the diagonal, and the channels'
covariance off it; :func:`residual_covariance`).

- ``noise = "sensor"``: the sensor noise, carried through the loop: ``N = n + G F``, ``n`` the
  outputs' white sensor noise (from the spectrum above the band), ``F`` the fed-back sensor
  noise that enters with the stick (found from the reported elevator, :mod:`.freqresp`), ``G``
  the matched LOES. Without feedback it is white and independent per channel. Measured at the
  paper's gains on the SITL in calm air (bench/fr_noise.py): sigma / scatter 0.94 (zeta), 1.03
  (omega_n); the white-only model gave 0.64 on zeta (q's noise is 4-6x white below 1 Hz there).
  Gusts are not sensor noise: in turbulence this model is optimistic (sigma / scatter 0.4).
- ``noise = "residual"``: white, per channel, the output-error residual power
  ``E|N_c|^2 = 2 sum_k |Y_c - T_c - G_c U|^2 / (2M - p_c)`` (``2M`` real residuals, ``p_c`` the
  channel's share of the fitted parameters; until 2026-12-22 without the 2, half the power):
  counts everything the fit leaves, the LOES misfit included (calm air, the quick start's pair
  at its target gains, 60 maneuvers: sigma / scatter 3.4 (zeta), 4.7 (omega_n), so conservative
  there; about 1.1-1.8 in turbulence by the earlier 0.8-1.3 without the 2, where gust noise
  dominates the misfit).
- ``noise = "residual_local"``: the residuals' cross-power per bin, averaged over neighbouring
  bins (:func:`.loop_noise.local_residual_cross`): coloured and correlated across channels like
  a gust response (for turbulence; in calm air it counts the misfit as noise, like
  ``"residual"``). Measured in docs/turbulence.md.

A local-polynomial (LPM) noise estimate from the residuals was tried and measured dominated by
the misfit, which is not smooth from bin to bin near the band's bottom (2.4x on zeta).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from groundtune.core.es_problem import DB_PER_NEPER, DEG_PER_RAD, PHASE_WEIGHT
from groundtune.core.freqresp import FrequencyResponses
from groundtune.core.loop_noise import closed_loop_noise, local_residual_cross

__all__ = ["noise_cross", "residual_covariance", "sandwich"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def noise_cross(fr: FrequencyResponses, model: ComplexArray, resid: ComplexArray, n_lin: int,
                noise: str) -> ComplexArray:
    """(M, C, C) noise cross-power ``E[N_c conj(N_d)]`` of the output transforms per bin.

    ``"sensor"``: ``N = n + G F`` (module docstring), ``G`` the matched LOES; ``"residual"``:
    white, independent channels of the residuals' power; ``"residual_local"``: the residuals'
    local cross-power per bin.
    """
    m, c = resid.shape
    if noise == "residual_local":
        return local_residual_cross(resid, 7.0 + n_lin * c)
    if noise == "residual":
        dof = max(2 * m - n_lin - 7.0 / c, 1.0)  # real dof left of the channel's 2M
        power = 2.0 * np.sum(np.abs(resid) ** 2, axis=0) / dof  # E|N|^2: Re, Im E|N|^2/2 each
        return np.asarray(np.repeat(np.diag(power).astype(np.complex128)[None], m, axis=0))
    cross = fr.feedback_cross if fr.feedback_cross.size == c else np.zeros(c)
    return closed_loop_noise(fr.noise_power, fr.feedback_power, cross, model)


def residual_covariance(cross: ComplexArray, forced: ComplexArray, weight: FloatArray
                        ) -> FloatArray:
    """Covariance of the weighted [dB; phase] residual vector from the bins' noise cross-power.

    The relative error ``e_c = N_c / (G_c U)`` of a bin is circular: its real (log-magnitude)
    and imaginary (phase) parts have ``cov(Re e_c, Re e_d) = cov(Im e_c, Im e_d) = Re x / 2``
    and ``cov(Re e_c, Im e_d) = -Im x / 2``, ``x = E[e_c conj(e_d)]``; bins are independent.
    """
    m, c = forced.shape
    rel = cross / (forced[:, :, None] * np.conj(forced[:, None, :]))
    root = np.sqrt(weight)
    scale = np.concatenate([DB_PER_NEPER * root, np.sqrt(PHASE_WEIGHT) * DEG_PER_RAD * root],
                           axis=1)  # (M, 2C): [dB channels, phase channels]
    half = 0.5 * rel
    block = np.block([[half.real, -half.imag], [half.imag, half.real]])  # (M, 2C, 2C)
    block = block * scale[:, :, None] * scale[:, None, :]
    full = np.zeros((2 * c * m, 2 * c * m))
    rows = (np.arange(2 * c)[None, :] * m + np.arange(m)[:, None])  # (M, 2C) residual index
    full[rows[:, :, None], rows[:, None, :]] = block
    return full


def sandwich(jac: FloatArray, var: FloatArray) -> FloatArray:
    """``H^-1 J^T S J H^-1`` with ``H = J^T J`` and ``S`` the residuals' covariance."""
    h_inv = np.linalg.pinv(jac.T @ jac, rcond=1e-13)
    middle = jac.T @ var @ jac
    cov = h_inv @ middle @ h_inv
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)
