"""Optional compiled fast path of the Ultra Stick 120 + elevator actuator (numba).

The same equations as :class:`~sitl_bridge.model.ultrastick120.UltraStick120` (table
aerodynamics on the same fixed grids, calibration, 6-DOF rigid body) and
:func:`~sitl_bridge.fcs.actuator.actuator_rate`, written once for numba's ``njit``. The
simulator uses it when numba is importable and the plant is an ``UltraStick120``; otherwise the
pure-Python classes run (same results to rounding, ~10x slower). A test checks that both paths
agree.

Why numba: a table-driven 6-DOF derivative in pure Python costs ~10–40 µs, and RK4 at 400 Hz
needs 1600 of them per simulated second, which caps the pure path near 20–70x real time; Monte
Carlo campaigns of tuning sessions need more.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from sitl_bridge.fcs.actuator import ActuatorSpec
    from sitl_bridge.model.ultrastick120 import UltraStick120

__all__ = ["HAVE_NUMBA", "FastPlant", "make_fast_plant"]

try:  # numba is optional: the pure-Python plant is the fallback
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(*args: Any, **kwargs: Any) -> Callable[[Any], Any]:  # type: ignore[no-redef]
        """Stand-in decorator when numba is missing (the fast path is then not used)."""
        if args and callable(args[0]):
            return args[0]  # type: ignore[no-any-return]
        return lambda f: f

FloatArray = NDArray[np.float64]
_DEG = math.pi / 180.0
_G0 = 9.80665
# prm layout
(P_NA, P_NB, P_ND, P_NPOS, P_DCMA, P_AREF, P_CMQ, P_S, P_B, P_C, P_M, P_C1, P_C2, P_C3, P_C4,
 P_C5, P_C6, P_C7, P_C8, P_C9, P_TMAX, P_TAU, P_RATE, P_LIM, P_NPR, P_NRR) = range(26)
_A0, _AST, _B0, _BST, _D0, _DST = -15.0, 0.25, -30.0, 5.0, -30.0, 5.0  # = aerodynamics grids


@njit(cache=True)
def _abd(tab: FloatArray, ncoef: int, nb: int, npos: int, ia: int, ta: float, ib: int,
         tb: float, mag_deg: float, k: int) -> float:  # pragma: no cover - compiled
    fd = mag_deg / _DST
    idx = min(int(fd), npos - 2)
    td = fd - idx
    total = 0.0
    for da_ in range(2):
        wa = ta if da_ == 1 else 1.0 - ta
        for db_ in range(2):
            wb = tb if db_ == 1 else 1.0 - tb
            base = (((ia + da_) * nb + ib + db_) * npos + idx) * ncoef + k
            total += wa * wb * ((1.0 - td) * tab[base] + td * tab[base + ncoef])
    return total


@njit(cache=True)
def _rot(rates: FloatArray, tab: FloatArray, n: int, ia: int, ta: float, rate: float,
         out: FloatArray) -> None:  # pragma: no cover - compiled
    mag = -rate if rate < 0.0 else rate
    j = int(np.searchsorted(rates[:n], mag, side="right")) - 1
    j = min(max(j, 0), n - 2)
    tr = (mag - rates[j]) / (rates[j + 1] - rates[j])
    i0 = (ia * n + j) * 3
    i1 = i0 + n * 3
    sign = -1.0 if rate < 0.0 else 1.0
    for k in range(3):
        lo = (1.0 - ta) * tab[i0 + k] + ta * tab[i1 + k]
        hi = (1.0 - ta) * tab[i0 + 3 + k] + ta * tab[i1 + 3 + k]
        out[k] += sign * (lo + tr * (hi - lo))


@njit(cache=True)
def _coefficients(alpha: float, beta: float, phat: float, qhat: float, rhat: float, de: float,
                  da: float, dr: float, base: FloatArray, ele: FloatArray, ail: FloatArray,
                  rud: FloatArray, prates: FloatArray, ptab: FloatArray, rrates: FloatArray,
                  rtab: FloatArray, prm: FloatArray, c: FloatArray) -> None:  # pragma: no cover
    na, nb, nd, npos = int(prm[P_NA]), int(prm[P_NB]), int(prm[P_ND]), int(prm[P_NPOS])
    fa = (alpha / _DEG - _A0) / _AST
    fa = 0.0 if not fa >= 0.0 else (na - 1.0 if fa > na - 1.0 else fa)  # edge beyond; NaN: 0
    ia = min(int(fa), na - 2)  # the last cell holds the last node (t = 1)
    ta = fa - ia
    fb = (beta / _DEG - _B0) / _BST
    fb = 0.0 if not fb >= 0.0 else (nb - 1.0 if fb > nb - 1.0 else fb)  # edge beyond; NaN: 0
    ib = min(int(fb), nb - 2)  # the last cell holds the last node (t = 1)
    tb = fb - ib
    i00 = (ia * nb + ib) * 6
    i10 = i00 + nb * 6
    w00, w01, w10, w11 = (1 - ta) * (1 - tb), (1 - ta) * tb, ta * (1 - tb), ta * tb
    for k in range(6):
        c[k] = w00 * base[i00 + k] + w01 * base[i00 + 6 + k] + w10 * base[i10 + k] \
            + w11 * base[i10 + 6 + k]
    fd = (de / _DEG - _D0) / _DST
    idx = min(max(int(fd), 0), nd - 2)
    td = fd - idx
    e00 = (ia * nd + idx) * 3
    e10 = e00 + nd * 3
    v00, v01, v10, v11 = (1 - ta) * (1 - td), (1 - ta) * td, ta * (1 - td), ta * td
    c[0] += v00 * ele[e00] + v01 * ele[e00 + 3] + v10 * ele[e10] + v11 * ele[e10 + 3]
    c[2] += v00 * ele[e00 + 1] + v01 * ele[e00 + 4] + v10 * ele[e10 + 1] + v11 * ele[e10 + 4]
    c[4] += (v00 * ele[e00 + 2] + v01 * ele[e00 + 5] + v10 * ele[e10 + 2] + v11 * ele[e10 + 5]
             + prm[P_DCMA] * ((_A0 + (ia + ta) * _AST) * _DEG - prm[P_AREF]) + prm[P_CMQ] * qhat)
    fbm = (nb - 1) - (ib + tb)
    ibm = min(int(fbm), nb - 2)
    tbm = fbm - ibm
    if da > 0.0:
        c[3] += _abd(ail, 1, nb, npos, ia, ta, ib, tb, da / _DEG, 0)
    elif da < 0.0:
        c[3] -= _abd(ail, 1, nb, npos, ia, ta, ibm, tbm, -da / _DEG, 0)
    if dr < 0.0:
        c[1] += _abd(rud, 2, nb, npos, ia, ta, ib, tb, -dr / _DEG, 0)
        c[5] += _abd(rud, 2, nb, npos, ia, ta, ib, tb, -dr / _DEG, 1)
    elif dr > 0.0:
        c[1] -= _abd(rud, 2, nb, npos, ia, ta, ibm, tbm, dr / _DEG, 0)
        c[5] -= _abd(rud, 2, nb, npos, ia, ta, ibm, tbm, dr / _DEG, 1)
    rot = np.zeros(3)
    if phat != 0.0:
        _rot(prates, ptab, int(prm[P_NPR]), ia, ta, phat, rot)
    if rhat != 0.0:
        _rot(rrates, rtab, int(prm[P_NRR]), ia, ta, rhat, rot)
    c[1] += rot[0]
    c[3] += rot[1]
    c[5] += rot[2]


@njit(cache=True)
def _deriv(x: FloatArray, cmd: float, u3: FloatArray, gust: FloatArray, base: FloatArray,
           ele: FloatArray, ail: FloatArray, rud: FloatArray, prates: FloatArray,
           ptab: FloatArray, rrates: FloatArray, rtab: FloatArray, prm: FloatArray,
           out: FloatArray) -> None:  # pragma: no cover - compiled
    s_ref, span, chord = prm[P_S], prm[P_B], prm[P_C]
    ua, va, wa = x[0] - gust[0], x[1] - gust[1], x[2] - gust[2]
    speed = math.sqrt(ua * ua + va * va + wa * wa)
    alpha = math.atan2(wa, ua)
    beta = math.asin(va / speed)
    half_v = 0.5 / speed
    c = np.empty(6)
    _coefficients(alpha, beta, (x[3] - gust[3]) * span * half_v,
                  (x[4] - gust[4]) * chord * half_v, (x[5] - gust[5]) * span * half_v,
                  x[12], u3[0], u3[1], base, ele, ail, rud, prates, ptab, rrates, rtab, prm, c)
    h = min(max(x[11], 0.0), 11000.0)
    rho = (101325.0 / (287.05287 * 288.15)) * (1.0 - 0.0065 * h / 288.15) ** (
        _G0 / (0.0065 * 287.05287) - 1.0)
    qs = 0.5 * rho * speed * speed * s_ref
    ca, sa = math.cos(alpha), math.sin(alpha)
    thr = min(max(u3[2], 0.0), 1.0)
    fx = qs * (c[2] * sa - c[0] * ca) + thr * prm[P_TMAX]
    fy = qs * c[1]
    fz = -qs * (c[0] * sa + c[2] * ca)
    qsb = qs * span
    ml = qsb * (c[3] * ca - c[5] * sa)
    mm = qs * chord * c[4]
    mn = qsb * (c[3] * sa + c[5] * ca)
    u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    sphi, cphi = math.sin(x[6]), math.cos(x[6])
    sth, cth = math.sin(x[7]), math.cos(x[7])
    spsi, cpsi = math.sin(x[8]), math.cos(x[8])
    inv_m = 1.0 / prm[P_M]
    out[0] = r * v - q * w + fx * inv_m - _G0 * sth
    out[1] = p * w - r * u + fy * inv_m + _G0 * sphi * cth
    out[2] = q * u - p * v + fz * inv_m + _G0 * cphi * cth
    out[3] = (prm[P_C1] * r + prm[P_C2] * p) * q + prm[P_C3] * ml + prm[P_C4] * mn
    out[4] = prm[P_C5] * p * r - prm[P_C6] * (p * p - r * r) + prm[P_C7] * mm
    out[5] = (prm[P_C8] * p - prm[P_C2] * r) * q + prm[P_C4] * ml + prm[P_C9] * mn
    qs_rc = q * sphi + r * cphi
    out[6] = p + sth / cth * qs_rc
    out[7] = q * cphi - r * sphi
    out[8] = qs_rc / cth
    out[9] = (u * cth * cpsi + v * (sphi * sth * cpsi - cphi * spsi)
              + w * (cphi * sth * cpsi + sphi * spsi))
    out[10] = (u * cth * spsi + v * (sphi * sth * spsi + cphi * cpsi)
               + w * (cphi * sth * spsi - sphi * cpsi))
    out[11] = u * sth - v * sphi * cth - w * cphi * cth
    lim = prm[P_LIM]
    cc = lim if cmd > lim else (-lim if cmd < -lim else cmd)
    rate = (cc - x[12]) / prm[P_TAU]
    rl = prm[P_RATE]
    out[12] = rl if rate > rl else (-rl if rate < -rl else rate)


@njit(cache=True)
def _integrate(x: FloatArray, t: float, t_end: float, n_grid: int, rate_hz: float, cmd: float,
               u3: FloatArray, gust: FloatArray, base: FloatArray, ele: FloatArray,
               ail: FloatArray, rud: FloatArray, prates: FloatArray, ptab: FloatArray,
               rrates: FloatArray, rtab: FloatArray, prm: FloatArray,
               tol: float) -> tuple[float, int]:  # pragma: no cover - compiled
    """RK4 from t to t_end in steps that end on every grid tick; x is updated in place."""
    k1, k2, k3, k4, xs = (np.empty(13), np.empty(13), np.empty(13), np.empty(13),
                          np.empty(13))
    while t < t_end - tol:
        t_next = min((n_grid + 1) / rate_hz, t_end)
        h = t_next - t
        h2 = 0.5 * h
        _deriv(x, cmd, u3, gust, base, ele, ail, rud, prates, ptab, rrates, rtab, prm, k1)
        for i in range(13):
            xs[i] = x[i] + h2 * k1[i]
        _deriv(xs, cmd, u3, gust, base, ele, ail, rud, prates, ptab, rrates, rtab, prm, k2)
        for i in range(13):
            xs[i] = x[i] + h2 * k2[i]
        _deriv(xs, cmd, u3, gust, base, ele, ail, rud, prates, ptab, rrates, rtab, prm, k3)
        for i in range(13):
            xs[i] = x[i] + h * k3[i]
        _deriv(xs, cmd, u3, gust, base, ele, ail, rud, prates, ptab, rrates, rtab, prm, k4)
        h6 = h / 6.0
        for i in range(13):
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        t = t_next
        if (n_grid + 1) / rate_hz <= t + tol:
            n_grid += 1
    return t, n_grid


class FastPlant:
    """Packed tables and parameters of one ``UltraStick120`` + actuator for the compiled path."""

    def __init__(self, plant: UltraStick120, act: ActuatorSpec) -> None:
        aero = plant.aero
        if aero.alpha_grid_deg[0] != _A0 or aero.alpha_grid_deg[1] - aero.alpha_grid_deg[0] != _AST:
            raise ValueError(f"compiled path expects the α grid from {_A0} deg by {_AST} deg, "
                             f"got {aero.alpha_grid_deg[:2]}")
        packed = aero.packed()
        self.base, self.ele, self.ail, self.rud = (packed["base"], packed["ele"], packed["ail"],
                                                   packed["rud"])
        self.prates, self.ptab = packed["prates"], packed["ptab"]
        self.rrates, self.rtab = packed["rrates"], packed["rtab"]
        prm = np.zeros(26)
        prm[[P_NA, P_NB, P_ND, P_NPOS]] = packed["dims"]
        prm[P_DCMA], prm[P_AREF], prm[P_CMQ] = aero.dcm_alpha, aero.alpha_ref, aero.cmq
        g = plant.geometry
        prm[P_S], prm[P_B], prm[P_C], prm[P_M] = g.area_m2, g.span_m, g.chord_m, plant.mass.mass_kg
        prm[P_C1:P_C9 + 1] = plant.mass.inertia_constants
        prm[P_TMAX] = plant.propulsion.max_thrust_n
        prm[P_TAU], prm[P_RATE], prm[P_LIM] = act.tau_s, act.rate_limit_rad_s, act.limit_rad
        prm[P_NPR], prm[P_NRR] = self.prates.size, self.rrates.size
        self.prm = prm

    def integrate(self, x: FloatArray, t: float, t_end: float, n_grid: int, rate_hz: float,
                  cmd: float, u3: FloatArray, gust: FloatArray, tol: float) -> tuple[float, int]:
        """Integrate ``x`` (13 states, updated in place) from ``t`` to ``t_end`` [s]."""
        t_out, n_out = _integrate(x, t, t_end, n_grid, rate_hz, cmd, u3, gust, self.base,
                                  self.ele, self.ail, self.rud, self.prates, self.ptab,
                                  self.rrates, self.rtab, self.prm, tol)
        return float(t_out), int(n_out)

    def derivatives(self, x: FloatArray, cmd: float, u3: FloatArray,
                    gust: FloatArray) -> FloatArray:
        """The 13-state derivative (airframe + elevator actuator), for tests."""
        out = np.empty(13)
        _deriv(x, cmd, u3, gust, self.base, self.ele, self.ail, self.rud, self.prates,
               self.ptab, self.rrates, self.rtab, self.prm, out)
        return out


def make_fast_plant(plant: object, act: ActuatorSpec) -> FastPlant | None:
    """A :class:`FastPlant` when numba is available and ``plant`` is an UltraStick120."""
    from sitl_bridge.model.ultrastick120 import UltraStick120

    if not HAVE_NUMBA or type(plant) is not UltraStick120:
        return None
    return FastPlant(plant, act)
