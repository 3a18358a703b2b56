"""Dryden turbulence (MIL-F-8785C, low altitude), seeded, in body axes.

Shaping filters driven by unit white noise, discretized (zero-order hold of the noise) at the
update step and scaled so that each linear channel has the MIL-F-8785C standard deviation:
σ_w = 0.1 W20, σ_u = σ_v = σ_w/(0.177 + 0.000823 h)^0.4, L_w = h, L_u = L_v =
h/(0.177 + 0.000823 h)^1.2 (h in ft). The q and r gusts follow from w and v
(q_g = +(s/V)/(1 + 4b s/(πV)) w_g, r_g = −(s/V)/(1 + 3b s/(πV)) v_g); p_g is the
first-order MIL form. Output ``(u_g, v_g, w_g, p_g, q_g, r_g)``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm, solve_discrete_lyapunov
from scipy.signal import tf2ss

__all__ = ["DrydenTurbulence", "dryden_scales"]

_FT = 0.3048
FloatArray = NDArray[np.float64]


def dryden_scales(w20_m_s: float, altitude_m: float) -> tuple[float, float, float, float]:
    """(σ_u = σ_v, σ_w [m/s], L_u = L_v, L_w [m]) of the low-altitude Dryden model."""
    h_ft = max(altitude_m / _FT, 10.0)
    k = 0.177 + 0.000823 * min(h_ft, 1000.0)
    sigma_w = 0.1 * w20_m_s
    return sigma_w / k**0.4, sigma_w, h_ft / k**1.2 * _FT, h_ft * _FT


class _Channel:
    """One discretized SIMO shaping filter scaled so output 0 has σ ``sigma0``."""

    def __init__(self, num: list[list[float]], den: list[float], sigma0: float,
                 dt_s: float) -> None:
        with warnings.catch_warnings():  # leading zeros of the padded numerators
            warnings.simplefilter("ignore")
            a, b, c, _ = tf2ss(np.array(num), np.array(den))
        ad = expm(a * dt_s)
        bd = np.linalg.solve(a, (ad - np.eye(a.shape[0])) @ b)
        p = solve_discrete_lyapunov(ad, bd @ bd.T)
        var0 = float(c[0] @ p @ c[0])
        self.ad, self.bd = ad, bd[:, 0]
        self.c = c * (sigma0 / math.sqrt(var0) if var0 > 0 else 0.0)
        self.x = np.zeros(a.shape[0])
        self._p = p

    def start(self, rng: np.random.Generator) -> None:
        """Draw the initial state from the stationary distribution."""
        lchol = np.linalg.cholesky(self._p + 1e-300 * np.eye(self._p.shape[0]))
        self.x = lchol @ rng.standard_normal(self.x.size)

    def step(self, noise: float) -> FloatArray:
        self.x = self.ad @ self.x + self.bd * noise
        out: FloatArray = self.c @ self.x
        return out


class DrydenTurbulence:
    """Seeded Dryden gusts updated every ``dt_s`` [s].

    Parameters
    ----------
    w20_m_s : wind speed at 20 ft [m/s]; altitude_m, airspeed_m_s : flight condition;
    span_m : wing span [m]; dt_s : update step [s]; rng : noise generator.
    """

    def __init__(self, w20_m_s: float, altitude_m: float, airspeed_m_s: float, span_m: float,
                 dt_s: float, rng: np.random.Generator) -> None:
        s_uv, s_w, l_uv, l_w = dryden_scales(w20_m_s, altitude_m)
        v, b = airspeed_m_s, span_m
        tu, tw = l_uv / v, l_w / v
        t4, t3 = 4.0 * b / (math.pi * v), 3.0 * b / (math.pi * v)
        r3 = math.sqrt(3.0)
        self._rng = rng
        self._u = _Channel([[0.0, 1.0]], [tu, 1.0], s_uv, dt_s)
        self._v = self._vertical_like(tu, t3, -1.0, r3, s_uv, v, dt_s)
        self._w = self._vertical_like(tw, t4, 1.0, r3, s_w, v, dt_s)
        lw_term = 0.8 * (math.pi * l_w / (4.0 * b)) ** (1.0 / 3.0)
        sigma_p = s_w * math.sqrt(lw_term * math.pi**2 / (8.0 * b * l_w))
        self._p = _Channel([[0.0, 1.0]], [t4, 1.0], sigma_p, dt_s)
        for ch in (self._u, self._v, self._w, self._p):
            ch.start(rng)

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw all further noise from ``rng``."""
        self._rng = rng

    @staticmethod
    def _vertical_like(tl: float, tr: float, sign: float, r3: float, sigma: float, v: float,
                       dt_s: float) -> _Channel:
        """Second-order Dryden channel with its rate gust: outputs (gust, ±rate gust)."""
        den2 = np.polymul([tl, 1.0], [tl, 1.0])
        den = np.polymul(den2, [tr, 1.0])
        num_gust = np.polymul([r3 * tl, 1.0], [tr, 1.0])
        num_rate = sign / v * np.polymul([r3 * tl, 1.0], [1.0, 0.0])
        num_rate = np.concatenate([np.zeros(num_gust.size - num_rate.size), num_rate])
        return _Channel([list(num_gust), list(num_rate)], list(den), sigma, dt_s)

    def step(self) -> tuple[float, float, float, float, float, float]:
        """Advance one update step; return the body-axis gust (m/s, m/s, m/s, rad/s ×3)."""
        n = self._rng.standard_normal(4)
        ug = float(self._u.step(float(n[0]))[0])
        vr = self._v.step(float(n[1]))
        wq = self._w.step(float(n[2]))
        pg = float(self._p.step(float(n[3]))[0])
        return ug, float(vr[0]), float(wq[0]), pg, float(wq[1]), float(vr[1])
