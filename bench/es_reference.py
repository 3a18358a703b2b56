"""A q/η + a_z/η equivalent-system match of the linearized closed loop (bench reference).

Independent of groundtune's identification (imports only sitl_bridge and scipy): the truth's
definition as issue #14 states it, written here for the invariance bench until
``sitl_bridge.truth`` provides its joint q/a_z match. The closed loop is the one of
:func:`sitl_bridge.truth.closed_loop_response` (airframe linearization, SAS, actuator lag,
transport delay, FCS hold); a_z (body-z specific force at the CG, in g) is linearized here by
central differences of the airframe's outputs. The LOES (θ, τ) is fitted jointly to q/η and
a_z/η on 40 log-spaced frequencies over the band, delay free, with the MIL-STD-1797A cost
(20 log10|G/Ĝ|)² + 0.01745 (∠G − ∠Ĝ [deg])² per point; the cost reported is per point and
channel pair (sum over the 2 × 40 terms / 40).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from sitl_bridge.config import SimConfig
from sitl_bridge.sim import default_plant, default_trim
from sitl_bridge.truth import open_loop_model

__all__ = ["ReferenceMatch", "reference_match", "closed_loop_q_az"]

G0 = 9.80665
N_FREQ = 40


@dataclass(frozen=True)
class ReferenceMatch:
    """The joint q/a_z match: ζ, ωn [rad/s], τ [s], θ, cost per point."""

    zeta: float
    omega_n: float
    tau_s: float
    theta: tuple[float, ...]
    cost: float


def _az_row(cfg: SimConfig) -> tuple[NDArray[np.float64], float]:
    """d(a_z [g])/dx and d(a_z)/d(elevator) of the airframe at trim (central differences)."""
    plant = default_plant(cfg.prop_advance_ratio)
    trim = default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
    x0, u0 = list(trim.state), list(trim.inputs)
    row = np.zeros(len(x0))
    for j in range(len(x0)):
        h = 1e-4
        xp, xm = list(x0), list(x0)
        xp[j] += h
        xm[j] -= h
        row[j] = (plant.outputs(xp, u0).az_g - plant.outputs(xm, u0).az_g) / (2 * h)
    je = list(plant.input_names).index("elevator")
    up, um = list(u0), list(u0)
    up[je] += 1e-5
    um[je] -= 1e-5
    d_elev = (plant.outputs(x0, up).az_g - plant.outputs(x0, um).az_g) / 2e-5
    return row, float(d_elev)


def closed_loop_q_az(cfg: SimConfig, omega: NDArray[np.float64]
                     ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Closed-loop q/η [(rad/s)/rad] and a_z/η [g/rad] of the linearized loop at ``omega``."""
    model = open_loop_model(cfg)
    trim = default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
    names = model.state_names
    iu, iw, iq = names.index("u"), names.index("w"), names.index("q")
    u0, w0 = trim.state[iu], trim.state[iw]
    c_alpha = np.zeros(len(names))
    c_alpha[iu], c_alpha[iw] = -w0 / (u0 * u0 + w0 * w0), u0 / (u0 * u0 + w0 * w0)
    c_az, d_az = _az_row(cfg)
    b = model.b[:, model.input_names.index("elevator")]
    s = 1j * np.asarray(omega, dtype=np.float64)
    eye = np.eye(len(names))
    p_alpha, p_q, p_az = (np.empty(s.size, dtype=np.complex128) for _ in range(3))
    for k, sk in enumerate(s):
        x = np.linalg.solve(sk * eye - model.a, b)
        p_alpha[k], p_q[k], p_az[k] = c_alpha @ x, x[iq], c_az @ x + d_az
    ts = 1.0 / cfg.fcs_rate_hz
    h = (1.0 - np.exp(-s * ts)) / (s * ts) * np.exp(-s * cfg.transport_delay_s) / (
        cfg.actuator_tau_s * s + 1.0)
    delta = h / (1.0 + h * (cfg.k_alpha * p_alpha + cfg.k_q * p_q))
    return p_q * delta, p_az * delta


def _loes(p: NDArray[np.float64], s: NDArray[np.complex128], v0: float
          ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    la, lq, le, ma, mq, me, tau = p
    den = s * s - (la + mq) * s + (la * mq - lq * ma)
    delay = np.exp(-s * tau)
    g_alpha = (le * s + (lq * me - mq * le)) / den
    g_q = (me * s + (ma * le - la * me)) / den
    g_az = (v0 / G0) * (s * g_alpha - g_q)
    return g_q * delay, g_az * delay


def reference_match(k_alpha: float, k_q: float, band_hz: tuple[float, float] = (0.2, 2.0),
                    config: SimConfig | None = None) -> ReferenceMatch:
    """The joint q/η, a_z/η equivalent-system match at the gains (see the module docstring)."""
    cfg = replace(SimConfig() if config is None else config, k_alpha=k_alpha, k_q=k_q)
    omega = 2.0 * math.pi * np.geomspace(band_hz[0], band_hz[1], N_FREQ)
    s = (1j * omega).astype(np.complex128)
    g_q, g_az = closed_loop_q_az(cfg, omega)
    v0 = cfg.airspeed_m_s

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        out = []
        for g, gh in zip((g_q, g_az), _loes(p, s, v0), strict=True):
            ratio = g / gh
            out.append(20.0 * np.log10(np.abs(ratio)))
            out.append(math.sqrt(0.01745) * np.degrees(np.angle(ratio)))
        return np.concatenate(out)

    best = None
    for start in ((-6.0, 1.0, -2.0, -20.0, -5.0, -90.0, 0.05),
                  (-4.0, 1.0, -0.5, -25.0, -4.0, -60.0, 0.03)):
        sol = least_squares(resid, np.array(start), x_scale="jac", max_nfev=4000,
                            xtol=1e-12, ftol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    p = best.x
    det = p[0] * p[4] - p[1] * p[3]
    wn = math.sqrt(det) if det > 0 else math.nan
    return ReferenceMatch(-(p[0] + p[4]) / (2 * wn), wn, float(p[6]),
                          tuple(float(v) for v in p[:6]), float(np.sum(best.fun**2) / N_FREQ))
