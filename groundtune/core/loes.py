"""Short-period low-order equivalent system (LOES) by frequency-domain equation error.

Model (Grauer's Eq. 1; x = [alpha, q] perturbations from trim, input the measured stick eta
delayed by the equivalent delay tau):

    d/dt alpha = L_alpha alpha + L_q q + L_eta eta(t - tau)
    d/dt q     = M_alpha alpha + M_q q + M_eta eta(t - tau)

    theta = [L_alpha, L_q, L_eta, M_alpha, M_q, M_eta],
    A = [[L_alpha, L_q], [M_alpha, M_q]] (the closed-loop short-period matrix), B = [L_eta, M_eta].

In the frequency domain (finite transforms over the record ``[0, T]``, trim removed per window,
no bias columns) the two equations are regressed separately on the same regressors
``X = [alpha(w), q(w), eta_tau(w)]`` (Eq. 3a, 3b), ``eta_tau(w) = eta(w) exp(-j w tau)`` plus the
record-edge terms of :func:`groundtune.core.delay.delayed_input` when the stick is not at trim at
the ends of the record. The transform of a derivative over
a finite record carries an end term:

    integral_0^T xdot exp(-j w t) dt = j w x(w) + x(T) exp(-j w T) - x(0).

q equation (3b)
    z_q = j w q(w) + q(T) exp(-j w T) - q(0) = M_alpha alpha(w) + M_q q(w) + M_eta eta_tau(w).

alpha equation (3a), two forms (``alpha_equation``):

``"az"`` (default)
    Kinematics for small perturbations, body z down: ``alpha_dot - q = (g / V0) Delta a_z``
    (a_z the body-z specific force, in m/s^2 here, gravity-perturbation term ``g sin(theta0)
    Delta theta / V0`` neglected), so

        z_alpha = q(w) + (g / V0) a_z(w) = L_alpha alpha(w) + L_q q(w) + L_eta eta_tau(w),

    with no derivative and no end term. Noisy alpha then enters only as a regressor. The
    accelerometer noise (0.03 g) weighs like an alpha noise of 0.03 g / V0 / w in the alpha_dot
    form, so this form has the lower noise above w ~ 5 rad/s, where the short period lives,
    and the lower errors-in-variables bias.
``"alpha_dot"``
    ``z_alpha = j w alpha(w) + alpha(T) exp(-j w T) - alpha(0)`` (the measured alpha on both
    sides; its noise is amplified by ``w`` in the dependent variable).

Both keep theta's meaning. Covariance ``"residual"`` (default): block-structured, each equation's
conventional (or coloured) covariance on the diagonal blocks and the cross-equation covariance
``c12 [Re(X^H X)]^{-1}`` off the diagonal (same regressors). When the delay was estimated with
standard error ``se_tau``, ``(d theta / d tau)(d theta / d tau)^T se_tau^2`` is added
(central difference), since theta is computed at tau-hat. Covariance ``"sensor"``: propagated
from the white sensor noise alone (each equation error as a per-bin combination of the alpha,
q and a_z noises, e.g. ``(j w - M_q) N_q - M_alpha N_alpha`` for the q equation). It leaves out
whatever residual the LOES structure cannot fit (deterministic, the same on every repetition)
and any process noise (turbulence): it predicts the scatter over repeated noisy maneuvers, which
is what is compared with the noise-free truth oracle, not the total model uncertainty.

Errors in variables: alpha (and q) are measured with noise and appear as regressors, so equation
error is biased (mostly towards smaller |L_alpha|, |M_alpha|, hence a low omega_n) in proportion
to the noise-to-signal power of alpha in the band. With the white sensor noise given
(:class:`SensorNoise`: per-bin power ``P = E|N(w)|^2 = sigma^2 dt^2 N`` of each transform), the fit
is bias-compensated (:func:`groundtune.core.regression.bias_compensated_least_squares`) with
``noise_xx = M diag(P_alpha, P_q, 0)`` for both equations and ``noise_xz = M [0, P_q, 0]`` for the
``"az"`` alpha equation (q appears in z_alpha and among the regressors); the q equation and the
``"alpha_dot"`` alpha equation need no ``noise_xz``, because ``Re(conj(N) j w N) = 0``. The bias
and the coverage of the bands are measured by ``bench/identification_coverage.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from groundtune.core.delay import delayed_input
from groundtune.core.loes_covariance import G0_M_S2, end_term_covariance, sensor_covariance
from groundtune.core.regression import (
    RegressionResult,
    bias_compensated_least_squares,
    complex_least_squares,
    cross_covariance,
    sandwich_covariance,
)
from groundtune.errors import IdentificationError

__all__ = [
    "THETA_NAMES",
    "ALPHA_EQUATIONS",
    "G0_M_S2",
    "COVARIANCES",
    "SensorNoise",
    "LoesSpectra",
    "LoesEstimate",
    "fit_short_period",
    "a_matrix",
    "b_matrix",
    "characteristic_polynomial",
    "loes_polynomials",
    "kinematic_alpha",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
AlphaEquation = Literal["az", "alpha_dot"]
SPoints = NDArray[np.complexfloating[Any, Any]]  # the Laplace variable's points

THETA_NAMES: tuple[str, ...] = ("L_alpha", "L_q", "L_eta", "M_alpha", "M_q", "M_eta")
ALPHA_EQUATIONS: tuple[str, ...] = ("az", "alpha_dot")
COVARIANCES: tuple[str, ...] = ("residual", "sensor")

_TAU_STEP_S = 1e-4  # central-difference step for d theta / d tau [s]


@dataclass(frozen=True)
class SensorNoise:
    """White measurement noise of single samples, and the per-bin power of its transform.

    Attributes
    ----------
    alpha_var, q_var, az_var : variances [rad^2], [rad^2/s^2], [g^2].
    bin_scale : ``dt^2 N`` [s^2]; a transform bin of white noise has ``E|N(w)|^2 = var bin_scale``.
    """

    alpha_var: float
    q_var: float
    az_var: float
    bin_scale: float

    @property
    def p_alpha(self) -> float:
        """Per-bin noise power of the alpha transform [rad^2 s^2]."""
        return self.alpha_var * self.bin_scale

    @property
    def p_q(self) -> float:
        """Per-bin noise power of the q transform [rad^2]."""
        return self.q_var * self.bin_scale

    @property
    def p_az(self) -> float:
        """Per-bin noise power of the a_z transform [g^2 s^2]."""
        return self.az_var * self.bin_scale


@dataclass(frozen=True)
class LoesSpectra:
    """Transforms of the trimmed signals on the identification grid, and their end values.

    Attributes
    ----------
    freq_hz : (M,) grid [Hz].
    duration_s : T, the span of the transforms [s].
    alpha, q, az, eta : (M,) transforms [rad s], [rad], [g s], [rad s].
    alpha_ends, q_ends : (start, end) values of the trimmed alpha [rad] and q [rad/s].
    v0_m_s : trim airspeed [m/s].
    """

    freq_hz: FloatArray
    duration_s: float
    alpha: ComplexArray
    q: ComplexArray
    az: ComplexArray
    eta: ComplexArray
    alpha_ends: tuple[float, float]
    q_ends: tuple[float, float]
    v0_m_s: float
    eta_samples: FloatArray | None = None
    dt_s: float | None = None

    @property
    def omega(self) -> FloatArray:
        """Angular frequencies [rad/s]."""
        return np.asarray(2.0 * np.pi * self.freq_hz, dtype=np.float64)

    def derivative(self, x: ComplexArray, ends: tuple[float, float]) -> ComplexArray:
        """Transform of dx/dt with the finite-record end term."""
        w = self.omega
        return np.asarray(
            1j * w * x + ends[1] * np.exp(-1j * w * self.duration_s) - ends[0],
            dtype=np.complex128,
        )


@dataclass(frozen=True)
class LoesEstimate:
    """Identified short-period LOES.

    Attributes
    ----------
    names : parameter names, :data:`THETA_NAMES`.
    theta : (6,) estimate [1/s, -, 1/s, 1/s^2, 1/s, 1/s^2].
    cov : (6, 6) covariance of theta.
    a_matrix : (2, 2) closed-loop short-period matrix.
    b_matrix : (2, 1) input matrix (input: stick delayed by tau) .
    poles : (2,) eigenvalues of A [rad/s], the one with non-negative imaginary part first.
    tau_s : delay applied to the stick [s].
    alpha_equation : form of the alpha equation used (``"az"`` or ``"alpha_dot"``).
    r_squared : (alpha equation, q equation) coefficients of determination.
    s2 : (alpha equation, q equation) residual variances per real observation.
    """

    names: tuple[str, ...]
    theta: FloatArray
    cov: FloatArray
    a_matrix: FloatArray
    b_matrix: FloatArray
    poles: NDArray[np.complex128]
    tau_s: float
    alpha_equation: str
    r_squared: tuple[float, float]
    s2: tuple[float, float]


def a_matrix(theta: FloatArray) -> FloatArray:
    """A = [[L_alpha, L_q], [M_alpha, M_q]] from theta."""
    return np.array([[theta[0], theta[1]], [theta[3], theta[4]]], dtype=np.float64)


def b_matrix(theta: FloatArray) -> FloatArray:
    """B = [[L_eta], [M_eta]] from theta."""
    return np.array([[theta[2]], [theta[5]]], dtype=np.float64)


def characteristic_polynomial(theta: FloatArray, s: SPoints) -> ComplexArray:
    """``D(s) = s^2 - (L_alpha + M_q) s + (L_alpha M_q - L_q M_alpha)``, det(sI - A), at ``s``."""
    la, lq, ma, mq = float(theta[0]), float(theta[1]), float(theta[3]), float(theta[4])
    return np.asarray(s * s - (la + mq) * s + (la * mq - lq * ma), dtype=np.complex128)


def loes_polynomials(theta: FloatArray, s: SPoints
                     ) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """``(N_alpha, N_q, D)`` at ``s``: the LOES's responses to the stick before its delay are
    ``alpha / eta = N_alpha / D`` and ``q / eta = N_q / D``, with
    ``N_alpha = L_eta s + L_q M_eta - M_q L_eta``, ``N_q = M_eta s + M_alpha L_eta -
    L_alpha M_eta`` and :func:`characteristic_polynomial` ``D`` (the ES match's model,
    :mod:`.es_problem`, and the ES prediction's, :mod:`.es_prediction`)."""
    la, lq, le, ma, mq, me = (float(v) for v in theta[:6])
    return (np.asarray(le * s + (lq * me - mq * le), dtype=np.complex128),
            np.asarray(me * s + (ma * le - la * me), dtype=np.complex128),
            characteristic_polynomial(theta, s))


def kinematic_alpha(q: ComplexArray, az_g: ComplexArray, s: SPoints, v0_m_s: float
                    ) -> ComplexArray:
    """alpha from q [rad/s] and a_z [g] by the output equation ``s alpha = q + (g / V0) a_z``
    (transforms or responses at ``s``; no vane needed)."""
    return np.asarray((q + (G0_M_S2 / v0_m_s) * az_g) / s, dtype=np.complex128)


def fit_short_period(
    spectra: LoesSpectra,
    tau_s: float,
    *,
    tau_se_s: float = 0.0,
    alpha_equation: AlphaEquation = "az",
    coloured: bool = False,
    bandwidth: int = 0,
    noise: SensorNoise | None = None,
    eiv: bool = True,
    covariance: str = "residual",
) -> LoesEstimate:
    """Fit theta by frequency-domain equation error (see the module docstring).

    Parameters
    ----------
    spectra : transforms of the trimmed signals.
    tau_s : delay of the stick [s].
    tau_se_s : standard error of tau [s]; its effect is added to cov(theta) when > 0.
    alpha_equation : ``"az"`` or ``"alpha_dot"``.
    coloured, bandwidth : coloured-residual covariance (see :mod:`groundtune.core.regression`).
    noise : white measurement noise of the samples; None: plain least squares, no
        sensor-noise terms.
    eiv : with ``noise``, bias-compensate the regressions (errors in variables).
    covariance : ``"residual"`` (from the fit residuals, default) or ``"sensor"`` (propagated
        from ``noise`` alone; see the module docstring). With ``noise`` both include the
        effect of the noisy end values of the derivative end terms, which is identical in
        every bin and so not seen by the per-bin residual variance.

    Returns
    -------
    LoesEstimate
    """
    if alpha_equation not in ALPHA_EQUATIONS:
        raise IdentificationError(
            f"unknown alpha equation {alpha_equation!r}; valid: {', '.join(ALPHA_EQUATIONS)}"
        )
    if covariance not in COVARIANCES or (covariance == "sensor" and noise is None):
        raise IdentificationError(
            f"covariance {covariance!r} needs one of {', '.join(COVARIANCES)} "
            "('sensor' also needs the sensor noise)"
        )
    fit = _Fit(alpha_equation, coloured, bandwidth, noise if eiv else None)
    x, fit_a, fit_q = fit.pair(spectra, tau_s)
    theta = np.concatenate([fit_a.theta, fit_q.theta])
    if covariance == "sensor" and noise is not None:
        cov = sensor_covariance(spectra, x, fit_a.info_inverse, theta, alpha_equation, noise)
    else:
        cov = _joint_covariance(x, fit_a, fit_q, bandwidth)
    if noise is not None:
        cov = cov + end_term_covariance(
            spectra, x, fit_a, alpha_equation, (noise.alpha_var, noise.q_var)
        )
    if tau_se_s > 0.0:
        plus = fit.pair(spectra, tau_s + _TAU_STEP_S)
        minus = fit.pair(spectra, tau_s - _TAU_STEP_S)
        d_theta = (_theta_of(plus) - _theta_of(minus)) / (2.0 * _TAU_STEP_S)
        cov = cov + np.outer(d_theta, d_theta) * tau_se_s**2
    a = a_matrix(theta)
    return LoesEstimate(
        names=THETA_NAMES,
        theta=theta,
        cov=cov,
        a_matrix=a,
        b_matrix=b_matrix(theta),
        poles=_sorted_poles(a),
        tau_s=float(tau_s),
        alpha_equation=alpha_equation,
        r_squared=(fit_a.r_squared, fit_q.r_squared),
        s2=(fit_a.s2, fit_q.s2),
    )


@dataclass(frozen=True)
class _Fit:
    """How the two equations are regressed."""

    alpha_equation: str
    coloured: bool
    bandwidth: int
    noise: SensorNoise | None

    def pair(
        self, spectra: LoesSpectra, tau_s: float
    ) -> tuple[ComplexArray, RegressionResult, RegressionResult]:
        """Regressors and the alpha- and q-equation regressions at delay ``tau_s``."""
        eta_tau = delayed_input(
            spectra.eta, spectra.freq_hz, tau_s, spectra.eta_samples, spectra.dt_s
        )
        x = np.column_stack([spectra.alpha, spectra.q, eta_tau])
        if self.alpha_equation == "az":
            z_alpha = spectra.q + (G0_M_S2 / spectra.v0_m_s) * spectra.az
        else:
            z_alpha = spectra.derivative(spectra.alpha, spectra.alpha_ends)
        z_q = spectra.derivative(spectra.q, spectra.q_ends)
        return x, self._regress(x, z_alpha, alpha_eq=True), self._regress(x, z_q, alpha_eq=False)

    def _regress(self, x: ComplexArray, z: ComplexArray, *, alpha_eq: bool) -> RegressionResult:
        if self.noise is None:
            return complex_least_squares(x, z, coloured=self.coloured, bandwidth=self.bandwidth)
        m = x.shape[0]
        p_alpha, p_q = self.noise.p_alpha, self.noise.p_q
        noise_xx = m * np.diag([p_alpha, p_q, 0.0])
        share_q = alpha_eq and self.alpha_equation == "az"
        noise_xz = m * np.array([0.0, p_q if share_q else 0.0, 0.0])
        return bias_compensated_least_squares(
            x, z, noise_xx, noise_xz, coloured=self.coloured, bandwidth=self.bandwidth
        )


def _theta_of(fits: tuple[ComplexArray, RegressionResult, RegressionResult]) -> FloatArray:
    return np.concatenate([fits[1].theta, fits[2].theta])


def _joint_covariance(
    x: ComplexArray, fit_a: RegressionResult, fit_q: RegressionResult, bandwidth: int
) -> FloatArray:
    """6x6 covariance: per-equation blocks and the cross-equation block."""
    if fit_a.coloured:
        residuals = np.column_stack([fit_a.residuals, fit_q.residuals])
        return sandwich_covariance(x, residuals, fit_a.info_inverse, bandwidth)
    cross = cross_covariance(fit_a, fit_q)
    cov = np.block([[fit_a.cov, cross], [cross.T, fit_q.cov]])
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)


def _sorted_poles(a: FloatArray) -> NDArray[np.complex128]:
    """Eigenvalues of A, non-negative imaginary part (or the larger real part) first."""
    poles = np.linalg.eigvals(a).astype(np.complex128)
    order = np.lexsort((-poles.real, -poles.imag))
    return np.asarray(poles[order], dtype=np.complex128)
