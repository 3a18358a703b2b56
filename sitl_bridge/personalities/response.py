"""The noise-free pitch-attitude command response θ/θ_cmd of a personality, measured on the
nonlinear simulation, and its second-order equivalent system.

:func:`measure_theta_response` flies a Schroeder-phased multisine pitch command (harmonics of
1/T over the band) for several periods in calm air without sensor noise or safety pilot, and
takes the ratio of the Fourier coefficients of θ and θ_cmd over the last periods (the first is
the transient). θ_cmd is the attitude the loop is asked to hold (FBWA: PTCH_TRIM_DEG + the
stick's demand; STABILIZED: FW_PSP_OFF + the stick's setpoint; both 25° at full stick in the
Ultra Stick 120 set-up, so θ_cmd = offset − η). :func:`fit_second_order` matches
ωn² e^{−τs} / (s² + 2ζωn s + ωn²) to it (least squares on the complex ratio) and reports the
MIL-STD-1797A mismatch cost (20/n) Σ (ΔdB² + 0.01745 Δdeg²). :func:`linear_theta_response`
is the same ratio from the linear loop (longitudinal airframe, actuator lag, transport delay,
ZOH, the personality's discrete controller; aliasing and the autothrottle ignored).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from sitl_bridge.config import SimConfig

__all__ = ["ThetaResponse", "SecondOrderFit", "measure_theta_response", "fit_second_order",
           "linear_theta_response"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class ThetaResponse:
    """θ/θ_cmd at the excited frequencies [Hz] (complex ratio)."""

    freqs_hz: FloatArray
    ratio: ComplexArray


@dataclass(frozen=True)
class SecondOrderFit:
    """ζ, ωn [rad/s], τ [s] of the equivalent system, and its mismatch cost."""

    zeta: float
    omega_n_rad_s: float
    tau_s: float
    mismatch: float


def _multisine(period_s: float, band_hz: tuple[float, float], amplitude: float,
               dt_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    k = np.arange(max(1, math.ceil(band_hz[0] * period_s)),
                  math.floor(band_hz[1] * period_s) + 1)
    freqs = k / period_s
    phases = -math.pi * k * (k - 1) / len(k)  # Schroeder
    t = np.arange(0.0, period_s, dt_s)
    u = np.sum(np.cos(2 * math.pi * np.outer(t, freqs) + phases), axis=1)
    return t, u * amplitude / np.max(np.abs(u)), freqs


def measure_theta_response(autopilot: str, params: Mapping[str, float] | None = None, *,
                           amplitude_deg: float = 1.0, period_s: float = 20.0,
                           periods: int = 3, band_hz: tuple[float, float] = (0.1, 2.0),
                           config: SimConfig | None = None) -> ThetaResponse:
    """θ/θ_cmd of ``autopilot`` ("arduplane" in FBWA, "px4" in STABILIZED) with ``params``.

    Raises
    ------
    sitl_bridge.sim.VehicleDeparted
        When the gains make the airplane leave its envelope.
    """
    from dataclasses import replace

    from sitl_bridge.sim import Simulation

    base = config or SimConfig()
    cfg = replace(base, autopilot=autopilot, noise_scale=0.0, turbulence_w20_m_s=0.0,
                  safety_pilot=False)
    sim = Simulation(cfg, autopilot_params=params)
    dt = 1.0 / cfg.integration_rate_hz
    t1, u1, freqs = _multisine(period_s, band_hz, math.radians(amplitude_deg), dt)
    n = len(t1)
    t = np.arange(periods * n) * dt
    sim.advance(1.0)
    sim.start_input(t, np.tile(u1, periods))
    sim.advance(period_s * (periods - 1))
    sim.start_recording()
    sim.advance(period_s)
    samples = sim.stop_recording()[1:]
    theta = np.array([s.pitch_rad for s in samples])
    eta = np.array([s.eta_rad for s in samples])
    ts = np.array([s.t_s for s in samples])
    basis = np.exp(-2j * math.pi * np.outer(freqs, ts))
    ratio = (basis @ (theta - theta.mean())) / (basis @ (-(eta - eta.mean())))
    return ThetaResponse(freqs, ratio)


def _model(p: FloatArray, s: ComplexArray) -> ComplexArray:
    zeta, wn, tau = p
    out: ComplexArray = wn**2 * np.exp(-tau * s) / (s**2 + 2 * zeta * wn * s + wn**2)
    return out


def fit_second_order(resp: ThetaResponse) -> SecondOrderFit:
    """The second-order equivalent system with delay matched to ``resp``."""
    s: ComplexArray = (2j * math.pi * resp.freqs_hz).astype(np.complex128)

    def residual(p: FloatArray) -> FloatArray:
        err = np.log(_model(p, s)) - np.log(resp.ratio)  # log: gain and phase weighted alike
        wrapped = np.angle(np.exp(1j * err.imag))
        return np.concatenate([err.real, wrapped])

    best = None
    for wn0 in (2.0, 4.0, 8.0):
        sol = least_squares(residual, np.array([0.7, wn0, 0.05]),
                            bounds=([0.02, 0.2, 0.0], [5.0, 40.0, 0.5]))
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    zeta, wn, tau = (float(v) for v in best.x)
    h = _model(best.x, s)
    d_db = 20 * np.log10(np.abs(h) / np.abs(resp.ratio))
    d_deg = np.degrees(np.angle(h / resp.ratio))
    mismatch = float(20.0 / len(s) * np.sum(d_db**2 + 0.01745 * d_deg**2))
    return SecondOrderFit(zeta, wn, tau, mismatch)


def linear_theta_response(autopilot: str, params: Mapping[str, float] | None = None, *,
                          freqs_hz: FloatArray | None = None,
                          config: SimConfig | None = None) -> ThetaResponse:
    """θ/θ_cmd of the linearized loop at ``freqs_hz`` (default: 0.1–2 Hz by 0.05 Hz)."""
    from dataclasses import replace

    from sitl_bridge.model.linearization import linearize
    from sitl_bridge.sim import Simulation

    cfg = replace(config or SimConfig(), autopilot=autopilot, noise_scale=0.0)
    sim = Simulation(cfg, autopilot_params=params)
    if sim.autopilot is None:
        raise ValueError("linear_theta_response needs the 'arduplane' or 'px4' personality")
    trim = sim.trim
    a, b = linearize(sim.plant, trim).block(("u", "w", "q", "theta"), ("elevator",))
    ctl = sim.autopilot.linear_model(trim.airspeed_m_s, trim.altitude_m)
    f = np.arange(2, 41) / 20.0 if freqs_hz is None else np.asarray(freqs_hz, dtype=float)
    t = ctl.dt_s
    out = np.zeros(len(f), dtype=np.complex128)
    for i, fk in enumerate(f):
        s = 2j * math.pi * fk
        z = np.exp(s * t)
        g = np.linalg.solve(s * np.eye(4) - a, b[:, 0])
        act = (np.exp(-s * cfg.transport_delay_s) / (cfg.actuator_tau_s * s + 1.0)
               * (1.0 - np.exp(-s * t)) / (s * t))
        g_theta, g_q = g[3] * act, g[2] * act
        c_cmd, c_theta, c_q = (ctl.c @ np.linalg.solve(z * np.eye(ctl.a.shape[0]) - ctl.a,
                                                       ctl.b) + ctl.d)[0]
        out[i] = g_theta * c_cmd / (1.0 - g_theta * c_theta - g_q * c_q)
    return ThetaResponse(f, out)
