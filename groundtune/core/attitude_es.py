"""Pitch-attitude command response as a second-order equivalent system with delay.

In an attitude-command mode (ArduPlane FBWA, PX4 Stabilized) the stick is a pitch-angle demand,
and the loop the pilot flies is theta / theta_cmd, not the short period's alpha/q response to an
elevator. This module identifies that response from one maneuver's *measured* stick command and
pitch attitude::

    theta / theta_cmd = K a0 exp(-s tau) / (s^2 + a1 s + a0),  a1 = 2 zeta omega_n, a0 = omega_n^2

by output error in the frequency domain (harmonics ``k / T`` of the record span inside the band,
finite Fourier transforms with the end correction), with the exact finite-record terms: on a
record ``[0, T]`` the transforms of a second-order system satisfy
``(s^2 + a1 s + a0) Theta = b exp(-s tau) U + (c0 + c1 s) - exp(-s T) (d0 + d1 s)`` whatever the
initial and final states (c from the state at 0, d at T). On the harmonics ``k / T``,
``exp(-s T) = 1``, so only ``e0 = c0 - d0`` and ``e1 = c1 - d1`` are identifiable: these two real
nuisance parameters absorb the end effects and the fit is unbiased on noise-free data even when
the maneuver does not start or end at rest.

Start: for each delay on a grid the equation above is linear in ``(a1, a0, b, c, d)`` (equation
error); the delay of the smallest output error is refined with all parameters by nonlinear least
squares. The covariance is ``sigma^2 (J^T J)^-1`` from the residuals (independent bins on the
``1/T`` grid), and ``gamma = [zeta, omega_n]`` with ``R`` follows from ``(a1, a0)`` by the
unscented transform of :mod:`groundtune.core.metrics` (smooth through ``zeta = 1``). By default
the output-error fit is then refined by the MIL-STD-1797A mismatch cost on the excited bins
(:class:`AttitudeEsOptions`), the definition of the estimator-free truth.

The result offers ``.metrics``, ``.delay`` and ``.loes`` (the equivalent system in state space:
``x = [theta, theta_dot]``) so that the tuner takes it like any identification.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from groundtune.core.delay import DelayEstimate
from groundtune.core.es_problem import PHASE_WEIGHT
from groundtune.core.fourier import finite_fourier, harmonic_grid
from groundtune.core.metrics import (
    MetricsEstimate,
    unscented_transform,
    zeta_omega_n_of_denominator,
)
from groundtune.errors import DataError, IdentificationError

__all__ = ["COSTS", "PHASE_WEIGHT", "AttitudeRecord", "AttitudeEsOptions", "AttitudeEsModel",
           "AttitudeEsIdentification", "identify_attitude_es", "zeta_omega_n_of_denominator",
           "METRIC_NAMES",
           "PARAMETER_NAMES", "second_order_response"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

METRIC_NAMES: tuple[str, ...] = ("zeta", "omega_n_rad_s")
PARAMETER_NAMES: tuple[str, ...] = ("a1_rad_s", "a0_rad2_s2", "b_rad2_s2", "tau_s", "e0", "e1")
_MIN_FREQUENCIES = 8  # 6 parameters, 2 equations per bin
COSTS = ("mismatch", "output_error")
# PHASE_WEIGHT (re-exported): the weight of the squared phase error [deg^2] against the
# squared gain error [dB^2], MIL-STD-1797A's, the frequency-response match's own


@dataclass(frozen=True)
class AttitudeRecord:
    """One maneuver on a uniform grid: vehicle time, pitch command and pitch attitude [rad]."""

    t_s: FloatArray
    theta_cmd_rad: FloatArray
    theta_rad: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        for name in ("theta_cmd_rad", "theta_rad"):
            x = np.asarray(getattr(self, name), dtype=np.float64)
            if x.shape != t.shape:
                raise DataError(f"signal {name} has shape {x.shape}, time has {t.shape}")
            if not np.all(np.isfinite(x)):
                raise DataError(f"signal {name} contains NaN or infinite values")
            object.__setattr__(self, name, x)
        if t.ndim != 1 or t.size < 16:
            raise DataError(f"an attitude record needs >= 16 samples on a 1-D axis, got {t.shape}")
        steps = np.diff(t)
        if np.any(steps <= 0.0) or np.ptp(steps) > 1e-3 * float(np.mean(steps)):
            raise DataError("attitude record time is not uniform and increasing: resample first")
        object.__setattr__(self, "t_s", t)

    @property
    def dt_s(self) -> float:
        """Sample interval [s]."""
        return float((self.t_s[-1] - self.t_s[0]) / (self.t_s.size - 1))

    @property
    def duration_s(self) -> float:
        """Record span T [s]."""
        return float(self.t_s[-1] - self.t_s[0])


@dataclass(frozen=True)
class AttitudeEsOptions:
    """Band [Hz], delay search range [s] and step, unscented-transform spread, and the cost.

    ``cost``: ``"mismatch"`` (default) refines the output-error start by the MIL-STD-1797A
    mismatch ``(20 log10 |Y/Y_hat|)^2 + 0.01745 (phase error [deg])^2`` on the bins whose command
    amplitude is at least ``min_input_fraction`` of the peak (the excited ones), the same
    definition the estimator-free truth uses (``groundtune.evaluation.attitude_truth``), so that
    the identified equivalent system and the truth differ by noise only, not by definition (a
    second-order equivalent of a higher-order loop depends on how the fit weighs frequency).
    ``"output_error"``: the output-error fit over all bins of the band.
    """

    band_hz: tuple[float, float] = (0.1, 3.0)
    tau_max_s: float = 0.4
    tau_step_s: float = 0.005
    ut_alpha: float = 1.0
    cost: str = "mismatch"
    min_input_fraction: float = 0.1

    def __post_init__(self) -> None:
        lo, hi = self.band_hz
        if not (0.0 < lo < hi and np.isfinite(hi)):
            raise DataError(f"band must satisfy 0 < f_min < f_max, got {self.band_hz!r} Hz")
        if self.cost not in COSTS:
            raise DataError(f"cost {self.cost!r}; valid: {', '.join(COSTS)}")
        if not 0.0 < self.min_input_fraction < 1.0:
            raise DataError(f"min_input_fraction must be in (0, 1), got "
                            f"{self.min_input_fraction!r}")
        if not (self.tau_max_s > 0.0 and 0.0 < self.tau_step_s <= self.tau_max_s):
            raise DataError(f"need 0 < tau_step_s <= tau_max_s, got {self.tau_step_s!r}, "
                            f"{self.tau_max_s!r}")


@dataclass(frozen=True)
class AttitudeEsModel:
    """The fitted equivalent system as a state-space pair (``x = [theta, theta_dot]``).

    ``theta``/``cov`` are :data:`PARAMETER_NAMES` values and covariance; ``names`` their names;
    ``gain`` the static gain K; ``residual_sigma`` the residual standard deviation per real
    part of a bin [rad s].
    """

    names: tuple[str, ...]
    theta: FloatArray
    cov: FloatArray
    a_matrix: FloatArray
    b_matrix: FloatArray
    poles: NDArray[np.complex128]
    gain: float
    residual_sigma: float


@dataclass(frozen=True)
class AttitudeEsIdentification:
    """What one maneuver gives: delay, equivalent system, metrics, grid."""

    delay: DelayEstimate
    loes: AttitudeEsModel
    metrics: MetricsEstimate
    freq_hz: FloatArray
    duration_s: float
    dt_s: float

    @property
    def method(self) -> str:
        """The identification method, as the journal names it."""
        return "attitude_es"

    @property
    def match_cost(self) -> float | None:
        """None: one theta/theta_cmd response, not the q/a_z match whose cost per point
        :mod:`.mismatch` judges (its limit is not this fit's), so no mismatch warning."""
        return None


def second_order_response(s: ComplexArray, zeta: float, omega_n: float, tau_s: float,
                          gain: float = 1.0) -> ComplexArray:
    """``K omega_n^2 exp(-s tau) / (s^2 + 2 zeta omega_n s + omega_n^2)`` at ``s``."""
    w2 = omega_n * omega_n
    out: ComplexArray = gain * w2 * np.exp(-s * tau_s) / (s * s + 2.0 * zeta * omega_n * s + w2)
    return out


def _columns(s: ComplexArray, u: ComplexArray, y: ComplexArray, tau: float) -> ComplexArray:
    """Regressors of ``s^2 Y = -a1 sY - a0 Y + b e^{-s tau} U + e0 + e1 s`` (1/T grid)."""
    return np.column_stack([-s * y, -y, np.exp(-s * tau) * u, np.ones_like(s), s])


def _model(p: FloatArray, s: ComplexArray, u: ComplexArray) -> ComplexArray:
    a1, a0, b, tau, e0, e1 = p
    out: ComplexArray = (b * np.exp(-s * tau) * u + e0 + e1 * s) / (s * s + a1 * s + a0)
    return out


def _stack(z: ComplexArray) -> FloatArray:
    return np.concatenate([z.real, z.imag])


def _equation_error(s: ComplexArray, u: ComplexArray, y: ComplexArray, tau: float) -> FloatArray:
    x = _columns(s, u, y, tau)
    sol, *_ = np.linalg.lstsq(np.vstack([x.real, x.imag]), _stack(s * s * y), rcond=None)
    a1, a0, b, e0, e1 = sol
    return np.array([a1, a0, b, tau, e0, e1], dtype=np.float64)


def _start(s: ComplexArray, u: ComplexArray, y: ComplexArray,
           opts: AttitudeEsOptions) -> FloatArray:
    best, best_cost = None, np.inf
    for tau in np.arange(0.0, opts.tau_max_s + 1e-12, opts.tau_step_s):
        p = _equation_error(s, u, y, float(tau))
        if not p[1] > 0.0:
            continue
        cost = float(np.sum(np.abs(y - _model(p, s, u)) ** 2))
        if cost < best_cost:
            best, best_cost = p, cost
    if best is None:
        raise IdentificationError("no delay in the search range gives a stable second-order "
                                  "fit (a0 <= 0 everywhere): the response is not second order")
    return best


def identify_attitude_es(record: AttitudeRecord,
                         options: AttitudeEsOptions = AttitudeEsOptions()
                         ) -> AttitudeEsIdentification:
    """Fit theta/theta_cmd of one maneuver (see the module docstring).

    Raises
    ------
    DataError
        Too few harmonics in the band for the record span, or the band above Nyquist.
    IdentificationError
        No command power in the band, no second-order fit, or a singular Jacobian.
    """
    span, dt = record.duration_s, record.dt_s
    freq = harmonic_grid(options.band_hz[0], options.band_hz[1], span)
    if freq.size < _MIN_FREQUENCIES:
        raise DataError(f"record of {span:.3g} s gives {freq.size} harmonics in the band "
                        f"{options.band_hz} Hz; need >= {_MIN_FREQUENCIES}")
    if freq[-1] > 0.5 / dt:
        raise DataError(f"band top {freq[-1]:.4g} Hz above the Nyquist frequency {0.5 / dt:.4g}")
    sig = np.column_stack([record.theta_cmd_rad, record.theta_rad])
    spectra = finite_fourier(sig - sig[0], dt, freq)
    u, y = spectra[:, 0], spectra[:, 1]
    if not np.any(np.abs(u) > 0.0):
        raise IdentificationError("the pitch command has no power in the band: no excitation")
    s: ComplexArray = np.asarray(2j * np.pi * freq, dtype=np.complex128)
    p0 = _start(s, u, y, options)

    def residual(p: FloatArray) -> FloatArray:
        return _stack(np.asarray(y - _model(p, s, u), dtype=np.complex128))

    fit = least_squares(residual, p0, method="lm", x_scale="jac")
    if options.cost == "output_error":
        return _result(fit.x, fit.fun, fit.jac, freq, record, options)
    keep = np.abs(u) >= options.min_input_fraction * float(np.max(np.abs(u)))
    if int(np.count_nonzero(keep)) < _MIN_FREQUENCIES:
        raise DataError(f"only {int(np.count_nonzero(keep))} bins carry >= "
                        f"{options.min_input_fraction:g} of the peak command amplitude; need >= "
                        f"{_MIN_FREQUENCIES} (excite the band more evenly)")
    sk, uk, yk = s[keep], u[keep], y[keep]
    weight = np.sqrt(PHASE_WEIGHT)

    def mismatch(p: FloatArray) -> FloatArray:
        ratio = yk / _model(p, sk, uk)
        return np.concatenate([20.0 * np.log10(np.abs(ratio)),
                               weight * np.degrees(np.angle(ratio))])

    fit = least_squares(mismatch, fit.x, method="lm", x_scale="jac")
    return _result(fit.x, fit.fun, fit.jac, freq[keep], record, options)


def _result(p: FloatArray, resid: FloatArray, jac: FloatArray, freq: FloatArray,
            record: AttitudeRecord, opts: AttitudeEsOptions) -> AttitudeEsIdentification:
    dof = resid.size - p.size
    sigma2 = float(resid @ resid) / max(dof, 1)
    try:
        cov = sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError as err:
        raise IdentificationError("singular Jacobian of the attitude fit") from err
    cov = 0.5 * (cov + cov.T)
    a1, a0, b, tau = (float(v) for v in p[:4])
    gamma = zeta_omega_n_of_denominator(p[:2])
    try:
        ut = unscented_transform(zeta_omega_n_of_denominator, p[:2], cov[:2, :2],
                                 alpha=opts.ut_alpha)
        alpha = opts.ut_alpha
    except IdentificationError:  # a sigma point with a0 <= 0: the linearised spread
        alpha = 1e-3
        ut = unscented_transform(zeta_omega_n_of_denominator, p[:2], cov[:2, :2], alpha=alpha)
    metrics = MetricsEstimate(METRIC_NAMES, gamma, ut.cov, "attitude_es", ut.mean, alpha)
    a_mat = np.array([[0.0, 1.0], [-a0, -a1]])
    model = AttitudeEsModel(PARAMETER_NAMES, np.asarray(p, dtype=np.float64), cov, a_mat,
                            np.array([[0.0], [b]]), np.linalg.eigvals(a_mat).astype(complex),
                            b / a0, float(np.sqrt(sigma2)))
    delay = DelayEstimate(tau_s=tau, se_s=float(np.sqrt(max(cov[3, 3], 0.0))), gain=b / a0,
                          estimated=True)
    return AttitudeEsIdentification(delay, model, metrics, freq, record.duration_s,
                                    record.dt_s)
