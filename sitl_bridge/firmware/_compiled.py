"""Compiled step-and-observe of :class:`~sitl_bridge.firmware.airframe_driver.AirframeDriver`.

One numba call per physics step: RK4 of the Ultra Stick 120 + elevator actuator through the
SITL's own compiled path (:func:`sitl_bridge.model._jit._integrate`, same equations and tables)
followed by everything the firmware reads (specific force from the state derivative, NED
velocity, magnetometer, air data, quaternion), written into one output vector. The pure-Python
driver path computes the same quantities (a test checks that both agree); this one exists
because the lock-step servers must answer thousands of frames per second.

Output layout (:data:`OUT_SIZE` floats): the 19 noisy channels in
:meth:`NoiseSpec.values` order — accel x/y/z, gyro p/q/r, mag x/y/z, static pressure [Pa],
dynamic pressure [Pa], temperature [°C], true airspeed, position N/E/D [m], velocity N/E/D —
then α [rad] and the quaternion w, x, y, z.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.model._jit import HAVE_NUMBA, FastPlant, _deriv, _integrate

if HAVE_NUMBA:
    from numba import njit
else:  # pragma: no cover - without numba the driver never calls this module
    def njit(*args: Any, **kwargs: Any) -> Callable[[Any], Any]:  # type: ignore[no-redef]
        """Stand-in decorator when numba is missing."""
        if args and callable(args[0]):
            return args[0]  # type: ignore[no-any-return]
        return lambda f: f

__all__ = ["OUT_SIZE", "step_observe", "observe"]

OUT_SIZE = 24
_G0 = 9.80665
FloatArray = NDArray[np.float64]


@njit(cache=True)
def _observe(x: FloatArray, cmd: float, u3: FloatArray, gust: FloatArray, mag_ned: FloatArray,
             home_alt: float, flying: bool, run_accel: float, base: FloatArray,
             ele: FloatArray, ail: FloatArray, rud: FloatArray, prates: FloatArray,
             ptab: FloatArray, rrates: FloatArray, rtab: FloatArray, prm: FloatArray,
             out: FloatArray) -> None:  # pragma: no cover - compiled
    phi, th, psi = x[6], x[7], x[8]
    sf, cf, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(th), math.cos(th),
                              math.sin(psi), math.cos(psi))
    r00, r01, r02 = ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss
    r10, r11, r12 = ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs
    r20, r21, r22 = -st, sf * ct, cf * ct
    u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    if flying:
        d = np.empty(13)
        _deriv(x, cmd, u3, gust, base, ele, ail, rud, prates, ptab, rrates, rtab, prm, d)
        out[0] = d[0] - (r * v - q * w) + _G0 * st
        out[1] = d[1] - (p * w - r * u) - _G0 * sf * ct
        out[2] = d[2] - (q * u - p * v) - _G0 * cf * ct
    else:
        fn, fe, fd = run_accel * cs, run_accel * ss, -_G0
        out[0] = r00 * fn + r10 * fe + r20 * fd
        out[1] = r01 * fn + r11 * fe + r21 * fd
        out[2] = r02 * fn + r12 * fe + r22 * fd
    out[3], out[4], out[5] = p, q, r
    mn, me, md = mag_ned[0], mag_ned[1], mag_ned[2]
    out[6] = r00 * mn + r10 * me + r20 * md
    out[7] = r01 * mn + r11 * me + r21 * md
    out[8] = r02 * mn + r12 * me + r22 * md
    h = min(max(x[11], 0.0), 11000.0)
    t_k = 288.15 - 0.0065 * h
    p_pa = 101325.0 * (t_k / 288.15) ** (_G0 / (0.0065 * 287.05287))
    rho = p_pa / (287.05287 * t_k)
    ua, va, wa = u - gust[0], v - gust[1], w - gust[2]
    tas = math.sqrt(ua * ua + va * va + wa * wa)
    out[9], out[10], out[11], out[12] = p_pa, 0.5 * rho * tas * tas, t_k - 273.15, tas
    out[13], out[14], out[15] = x[9], x[10], home_alt - x[11]
    out[16] = r00 * u + r01 * v + r02 * w
    out[17] = r10 * u + r11 * v + r12 * w
    out[18] = r20 * u + r21 * v + r22 * w
    out[19] = math.atan2(wa, ua) if tas > 0.0 else 0.0
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * th), math.sin(0.5 * th)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    out[20] = cr * cp * cy + sr * sp * sy
    out[21] = sr * cp * cy - cr * sp * sy
    out[22] = cr * sp * cy + sr * cp * sy
    out[23] = cr * cp * sy - sr * sp * cy


@njit(cache=True)
def _step_observe(x: FloatArray, dt: float, sub_rate_hz: float, cmd: float, u3: FloatArray,
                  gust: FloatArray, mag_ned: FloatArray, home_alt: float, base: FloatArray,
                  ele: FloatArray, ail: FloatArray, rud: FloatArray, prates: FloatArray,
                  ptab: FloatArray, rrates: FloatArray, rtab: FloatArray, prm: FloatArray,
                  out: FloatArray) -> None:  # pragma: no cover - compiled
    _integrate(x, 0.0, dt, 0, sub_rate_hz, cmd, u3, gust, base, ele, ail, rud, prates, ptab,
               rrates, rtab, prm, 1e-9)
    _observe(x, cmd, u3, gust, mag_ned, home_alt, True, 0.0, base, ele, ail, rud, prates, ptab,
             rrates, rtab, prm, out)


def step_observe(fp: FastPlant, x: FloatArray, dt: float, sub_rate_hz: float, cmd: float,
                 u3: FloatArray, gust: FloatArray, mag_ned: FloatArray, home_alt: float,
                 out: FloatArray) -> None:
    """Integrate ``x`` (13 states, in place) over ``dt`` in steps of 1/``sub_rate_hz``, then
    fill ``out`` (:data:`OUT_SIZE`) with what the firmware reads."""
    _step_observe(x, dt, sub_rate_hz, cmd, u3, gust, mag_ned, home_alt, fp.base, fp.ele, fp.ail,
                  fp.rud, fp.prates, fp.ptab, fp.rrates, fp.rtab, fp.prm, out)


def observe(fp: FastPlant, x: FloatArray, cmd: float, u3: FloatArray, gust: FloatArray,
            mag_ned: FloatArray, home_alt: float, flying: bool, run_accel: float,
            out: FloatArray) -> None:
    """Fill ``out`` for state ``x`` without integrating (start, ground phases)."""
    _observe(x, cmd, u3, gust, mag_ned, home_alt, flying, run_accel, fp.base, fp.ele, fp.ail,
             fp.rud, fp.prates, fp.ptab, fp.rrates, fp.rtab, fp.prm, out)
