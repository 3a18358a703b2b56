"""The truth oracle: the closed-loop short-period metrics the tuner is judged by.

A LOES is only an equivalent of the higher-order loop (actuator lag, transport delay, FCS
sampling, the nonlinear 6-DOF airframe), so its "true" value depends on how it is fitted. The
truth is therefore defined as the **noise-free limit of the project's identifier**
(:func:`groundtune.core.identify.identify`) for the scenario's maneuver: the same excitation,
record span, band and regression applied to the noise-free, turbulence-free, bias-free nonlinear
closed loop at the given gains. It is deterministic and independent of any noise seed.

Reported beside it:

- ``fr_match``: the classic LOES match (MIL-STD-1797 style) of a 2nd-order-plus-delay model
  (the same A(θ), B(θ) structure, one delay) to the closed-loop frequency responses α/η and q/η
  of the linearized loop (airframe 12-state linearization, SAS, actuator lag, transport delay,
  FCS zero-order hold), cost Σ (20 log₁₀|G/Ĝ|)² + 0.01745 (∠G − ∠Ĝ [deg])² over the band;
- ``open_loop``: the bare-airframe modes at the trim.

Results are cached (same arguments → the same object, no re-simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from sitl_bridge.config import SimConfig
from sitl_bridge.model.linearization import AirframeModes, LinearModel, airframe_modes, linearize
from sitl_bridge.sim import Simulation, default_plant, default_trim, fly_maneuver

if TYPE_CHECKING:
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions

__all__ = ["TruthResult", "FrequencyMatch", "truth", "closed_loop_response", "fr_match",
           "open_loop_model"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
_N_FREQ = 40


@dataclass(frozen=True)
class FrequencyMatch:
    """Classic LOES match to the closed-loop frequency response.

    Attributes
    ----------
    zeta, omega_n : damping ratio and natural frequency [rad/s] of the matched A.
    tau_s : matched equivalent delay [s].
    theta : [L_α, L_q, L_η, M_α, M_q, M_η] of the matched model.
    cost : mismatch cost per frequency point (MIL-STD-1797 weighting).
    omega_rad_s : the frequencies used [rad/s].
    """

    zeta: float
    omega_n: float
    tau_s: float
    theta: tuple[float, ...]
    cost: float
    omega_rad_s: tuple[float, ...]


@dataclass(frozen=True)
class TruthResult:
    """The truth at one set of gains.

    Attributes
    ----------
    k_alpha, k_q : the gains [rad/rad], [s].
    metrics : (ζ, ωn [rad/s]) of the identifier's noise-free limit (NaN if it failed).
    metric_names : names of ``metrics`` as the identifier reports them.
    theta : the identifier's LOES parameters (θ names in ``theta_names``).
    tau_s : the identifier's equivalent delay [s].
    poles : closed-loop LOES poles [rad/s].
    fr_match : the classic frequency-response LOES match.
    open_loop : bare-airframe modes at the trim.
    error : the identifier's error message if it failed, else None.
    """

    k_alpha: float
    k_q: float
    metrics: tuple[float, float]
    metric_names: tuple[str, ...]
    theta: tuple[float, ...]
    theta_names: tuple[str, ...]
    tau_s: float
    poles: tuple[complex, ...]
    fr_match: FrequencyMatch
    open_loop: AirframeModes
    error: str | None = None

    @property
    def zeta(self) -> float:
        """Damping ratio of the truth."""
        return self.metrics[0]

    @property
    def omega_n(self) -> float:
        """Natural frequency of the truth [rad/s]."""
        return self.metrics[1]


def truth(k_alpha: float, k_q: float, *, config: SimConfig | None = None,
          excitation: ExcitationSpec | None = None, options: IdentifyOptions | None = None,
          lead_s: float = 1.0, tail_s: float = 1.0) -> TruthResult:
    """The truth oracle at gains ``(k_alpha [rad/rad], k_q [s])``.

    ``config`` gives the flight condition and FCS (its gains, noise and turbulence are ignored);
    ``excitation``, ``lead_s``, ``tail_s`` and ``options`` must be the scenario's (defaults: a
    10-s, 1° multisine over 0.1–2 Hz and the identifier's default options).
    """
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions

    cfg = SimConfig() if config is None else config
    exc = ExcitationSpec("multisine", math.radians(1.0), 10.0) if excitation is None else excitation
    opts = IdentifyOptions() if options is None else options
    clean = replace(cfg, noise_scale=0.0, turbulence_w20_m_s=0.0, sensor_biases=(),
                    k_alpha=float(k_alpha), k_q=float(k_q))
    return _truth_cached(clean, exc, opts, float(lead_s), float(tail_s))


@lru_cache(maxsize=512)
def _truth_cached(cfg: SimConfig, exc: ExcitationSpec, opts: IdentifyOptions, lead_s: float,
                  tail_s: float) -> TruthResult:
    from groundtune.core.identify import identify
    from groundtune.errors import GroundtuneError

    record = fly_maneuver(Simulation(cfg, seed=0), exc, lead_s=lead_s, tail_s=tail_s)
    model = open_loop_model(cfg)
    modes = airframe_modes(model)
    try:
        idn = identify(record, opts)
    except (GroundtuneError, ArithmeticError, ValueError) as err:
        match = fr_match(cfg, opts.band_hz, None)
        nan = (math.nan, math.nan)
        return TruthResult(cfg.k_alpha, cfg.k_q, nan, ("zeta", "omega_n_rad_s"), (), (),
                           math.nan, (), match, modes, f"{type(err).__name__}: {err}")
    theta = tuple(float(v) for v in idn.loes.theta)
    match = fr_match(cfg, opts.band_hz, (*theta, float(idn.delay.tau_s)))
    values = tuple(float(v) for v in idn.metrics.values)
    return TruthResult(cfg.k_alpha, cfg.k_q, (values[0], values[1]), tuple(idn.metrics.names),
                       theta, tuple(idn.loes.names), float(idn.delay.tau_s),
                       tuple(complex(p) for p in idn.loes.poles), match, modes)


@lru_cache(maxsize=32)
def open_loop_model(cfg: SimConfig) -> LinearModel:
    """12-state linearization of the default airframe at the configuration's trim."""
    trim = default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
    return linearize(default_plant(cfg.prop_advance_ratio), trim)


def closed_loop_response(cfg: SimConfig, omega: FloatArray) -> tuple[ComplexArray, ComplexArray]:
    """Closed-loop α/η and q/η [rad/rad, (rad/s)/rad] of the linearized loop at ``omega``.

    δ = H (η − k_α α − k_q q), H(s) = ZOH(s) e^{−T_d s}/(τ s + 1), ZOH = (1 − e^{−sT})/(sT).
    """
    model = open_loop_model(cfg)
    trim = default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
    names = model.state_names
    iu, iw, iq = names.index("u"), names.index("w"), names.index("q")
    u0, w0 = trim.state[iu], trim.state[iw]
    v2 = u0 * u0 + w0 * w0
    c_alpha = np.zeros(len(names))
    c_alpha[iu], c_alpha[iw] = -w0 / v2, u0 / v2
    b = model.b[:, model.input_names.index("elevator")]
    s = 1j * np.asarray(omega, dtype=np.float64)
    eye = np.eye(len(names))
    p_alpha = np.empty(s.size, dtype=np.complex128)
    p_q = np.empty(s.size, dtype=np.complex128)
    for k, sk in enumerate(s):
        x = np.linalg.solve(sk * eye - model.a, b)
        p_alpha[k], p_q[k] = c_alpha @ x, x[iq]
    ts = 1.0 / cfg.fcs_rate_hz
    h = (1.0 - np.exp(-s * ts)) / (s * ts) * np.exp(-s * cfg.transport_delay_s) / (
        cfg.actuator_tau_s * s + 1.0)
    delta = h / (1.0 + h * (cfg.k_alpha * p_alpha + cfg.k_q * p_q))
    return p_alpha * delta, p_q * delta


def _loes_response(params: FloatArray, s: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    la, lq, le, ma, mq, me, tau = params
    den = s * s - (la + mq) * s + (la * mq - lq * ma)
    delay = np.exp(-s * tau)
    alpha = (le * s + (lq * me - mq * le)) / den * delay
    q = (me * s + (ma * le - la * me)) / den * delay
    return alpha, q


def fr_match(cfg: SimConfig, band_hz: tuple[float, float],
             start: tuple[float, ...] | None) -> FrequencyMatch:
    """Fit the LOES (θ, τ) to the closed-loop α/η and q/η over ``band_hz``."""
    omega = 2.0 * math.pi * np.geomspace(band_hz[0], band_hz[1], _N_FREQ)
    s: ComplexArray = (1j * omega).astype(np.complex128)
    g_alpha, g_q = closed_loop_response(cfg, omega)
    x0 = np.array(start if start is not None else (-6.0, 1.0, -2.0, -20.0, -5.0, -90.0, 0.05))

    def resid(p: FloatArray) -> FloatArray:
        a_hat, q_hat = _loes_response(p, s)
        out = []
        for g, gh in ((g_alpha, a_hat), (g_q, q_hat)):
            ratio = g / gh
            out.append(20.0 * np.log10(np.abs(ratio)))
            out.append(math.sqrt(0.01745) * np.degrees(np.angle(ratio)))
        return np.concatenate(out)

    sol = least_squares(resid, x0, x_scale="jac", max_nfev=2000)
    p = sol.x
    a = np.array([[p[0], p[1]], [p[3], p[4]]])
    det, tr = float(np.linalg.det(a)), float(np.trace(a))
    wn = math.sqrt(det) if det > 0 else math.nan
    zeta = -tr / (2.0 * wn) if det > 0 else math.nan
    return FrequencyMatch(zeta, wn, float(p[6]), tuple(float(v) for v in p[:6]),
                          float(np.sum(sol.fun**2) / omega.size), tuple(float(w) for w in omega))
