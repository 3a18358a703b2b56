"""Aerodynamic coefficients of the Ultra Stick 120 from the NASA FASER tunnel tables.

The project's data file ``sitl_bridge/data/ultrastick120_aero.npz`` (made by
``scripts/convert_aero.py``) holds the tables with native α; it is read at the edge
(:func:`sitl_bridge.aero_data.load_tables`) and the arrays passed in. At construction they are
resampled
onto fixed grids (α every 0.25°, β every 5°, δ every 5°) that contain every original breakpoint,
so multilinear interpolation on the fine grid reproduces the original piecewise-linear tables
exactly, while the hot loop needs only one index computation per axis and plain floats.

Conventions: stability axes, coefficients [CD, CY, CL, Cl, Cm, Cn]; deflections positive
trailing edge down (elevator), standard signs for aileron and rudder; rates non-dimensional.
α, β are clamped to the tables' range (−5…40°, ±30°); deflections and rates are extrapolated
linearly beyond their last breakpoints. Power increments are read at a fixed advance ratio J.

Calibration (notes §5.2, option A): ``Cm += dcm_alpha * (α − alpha_ref)`` and the pitch damping
``Cm += cmq_eff * q̂`` (DATCOM Cmq replaced; CLq and α̇ terms not modelled).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["AeroCalibration", "AeroModel", "DEFAULT_CALIBRATION", "DATA_FILE"]

_DEG = math.pi / 180.0
_ALPHA_MIN_DEG, _ALPHA_MAX_DEG, _ALPHA_STEP_DEG = -15.0, 40.0, 0.25
_ALPHA_DATA_MIN_DEG = -5.0
"""The source tables start at α = −5°; the fine grid continues their first cell's slope down to
_ALPHA_MIN_DEG (held constant, the tables would leave only the calibration's destabilizing
ΔCmα below −5°: the airframe diverged nose-down as soon as a gust took α there)."""
_BETA_MIN_DEG, _BETA_MAX_DEG, _BETA_STEP_DEG = -30.0, 30.0, 5.0
_DEFL_MIN_DEG, _DEFL_MAX_DEG, _DEFL_STEP_DEG = -30.0, 30.0, 5.0
DATA_FILE = "ultrastick120_aero.npz"


@dataclass(frozen=True)
class AeroCalibration:
    """Effective pitch-moment calibration.

    Attributes
    ----------
    dcm_alpha_per_rad : ΔCmα added to the table Cm [1/rad].
    alpha_ref_rad : α about which ΔCmα pivots (re-sets Cm0) [rad].
    cmq_eff : pitch damping per q̂ = q c̄/2V (replaces DATCOM Cmq, lumps Cmα̇).

    The defaults are the notes' option A (ΔCmα = +0.25, Cmq_eff = −4.83) refined numerically so
    that the 4-state linearization at 24.384 m/s, 304.8 m, J = 0.7 gives ωn = 7.300 rad/s,
    ζ = 0.800; pivoting at the original trim α keeps the trim (α 2.33°, δe −3.74°).
    """

    dcm_alpha_per_rad: float = 0.2492414
    alpha_ref_rad: float = 2.33 * _DEG
    cmq_eff: float = -4.834289


DEFAULT_CALIBRATION = AeroCalibration()


def _grid(lo: float, hi: float, step: float) -> NDArray[np.float64]:
    return np.linspace(lo, hi, int(round((hi - lo) / step)) + 1)


def _interp_axis(x: NDArray[np.float64], xp: NDArray[np.float64], fp: NDArray[np.float64],
                 axis: int, extrapolate: bool) -> NDArray[np.float64]:
    """Piecewise-linear resampling of ``fp`` along ``axis`` (clamped or linearly extrapolated)."""
    fp = np.moveaxis(fp, axis, 0)
    idx = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    t = (x - xp[idx]) / (xp[idx + 1] - xp[idx])
    if not extrapolate:
        t = np.clip(t, 0.0, 1.0)
    shape = (-1,) + (1,) * (fp.ndim - 1)
    out = fp[idx] * (1.0 - t.reshape(shape)) + fp[idx + 1] * t.reshape(shape)
    return np.moveaxis(out, 0, axis)


def _extend_low(fine: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Prepend ``n`` rows along axis 0 that continue the slope of the first two rows."""
    step = fine[0] - fine[1]
    k = np.arange(n, 0, -1, dtype=np.float64).reshape((-1,) + (1,) * (fine.ndim - 1))
    return np.concatenate([fine[0] + k * step, fine], axis=0)


def _at_j(data: NDArray[np.float64], j_grid: NDArray[np.float64], axis: int,
          j: float) -> NDArray[np.float64]:
    """Slice a table at advance ratio ``j`` (linear in J, clamped)."""
    out: NDArray[np.float64] = np.take(_interp_axis(np.array([j]), j_grid, data, axis, False),
                                       0, axis=axis)
    return out


class AeroModel:
    """Table aerodynamics with calibration, evaluated with plain floats.

    Parameters
    ----------
    tables : arrays of the data file (:func:`sitl_bridge.aero_data.load_tables`; native α,
        degrees).
    calibration : the pitch-moment calibration.
    advance_ratio : propeller J for the power-dependent tables (0.7 = power-off reference).
    """

    def __init__(self, tables: dict[str, NDArray[np.float64]],
                 calibration: AeroCalibration = DEFAULT_CALIBRATION,
                 advance_ratio: float = 0.7) -> None:
        t = tables
        self.calibration = calibration
        self.advance_ratio = advance_ratio
        self.alpha_grid_deg = _grid(_ALPHA_MIN_DEG, _ALPHA_MAX_DEG, _ALPHA_STEP_DEG)
        self._data_alpha_deg = _grid(_ALPHA_DATA_MIN_DEG, _ALPHA_MAX_DEG, _ALPHA_STEP_DEG)
        self.beta_grid_deg = _grid(_BETA_MIN_DEG, _BETA_MAX_DEG, _BETA_STEP_DEG)
        self.defl_grid_deg = _grid(_DEFL_MIN_DEG, _DEFL_MAX_DEG, _DEFL_STEP_DEG)
        self._na, self._nb, self._nd = (self.alpha_grid_deg.size, self.beta_grid_deg.size,
                                        self.defl_grid_deg.size)
        self._build_base(t, advance_ratio)
        self._build_controls(t, advance_ratio)
        self._build_rotary(t)
        self.dcm_alpha = calibration.dcm_alpha_per_rad
        self.alpha_ref = calibration.alpha_ref_rad
        self.cmq = calibration.cmq_eff

    # ------------------------------------------------------------------ table building
    def _on_alpha(self, data: NDArray[np.float64], alpha: NDArray[np.float64]
                  ) -> NDArray[np.float64]:
        """Resample axis 0 (α, degrees) on the fine grid: clamped within the data, linear below."""
        fine = _interp_axis(self._data_alpha_deg, alpha, data, 0, False)
        return _extend_low(fine, self.alpha_grid_deg.size - self._data_alpha_deg.size)

    def _on_ab(self, data: NDArray[np.float64], alpha: NDArray[np.float64],
               beta: NDArray[np.float64]) -> NDArray[np.float64]:
        data = self._on_alpha(data, alpha)
        return _interp_axis(self.beta_grid_deg, beta, data, 1, False)

    def _build_base(self, t: dict[str, NDArray[np.float64]], j: float) -> None:
        base = t["C6_bas__data"]
        power = _at_j(t["dC6_pow__data"], t["dC6_pow__J"], 2, j)
        total = base + power  # same (alpha, beta) breakpoints
        fine = self._on_ab(total, t["C6_bas__alpha"], t["C6_bas__beta"])
        self.base_table = fine  # (na, nb, 6)
        self._base = [float(v) for v in fine.reshape(-1)]

    def _build_controls(self, t: dict[str, NDArray[np.float64]], j: float) -> None:
        ele = _at_j(t["dC3_ele__data"], t["dC3_ele__J"], 2, j)  # (a, de, 3)
        ele = self._on_alpha(ele, t["dC3_ele__alpha"])
        ele = _interp_axis(self.defl_grid_deg, t["dC3_ele__ele"], ele, 1, True)
        self.elevator_table = ele  # (na, nd, [CD, CL, Cm])
        self._ele = [float(v) for v in ele.reshape(-1)]
        ail = self._on_ab(t["dC1_ail__data"], t["dC1_ail__alpha"], t["dC1_ail__beta"])
        pos = self.defl_grid_deg[self.defl_grid_deg >= 0.0]
        ail = _interp_axis(pos, t["dC1_ail__ail"], ail, 2, True)  # (na, nb, nd+) dCl
        self._ail = [float(v) for v in ail.reshape(-1)]
        rud = _at_j(t["dC2_rud__data"], t["dC2_rud__J"], 3, j)  # (a, b, dr, 2)
        rud = self._on_ab(rud, t["dC2_rud__alpha"], t["dC2_rud__beta"])
        rud = _interp_axis(-pos, t["dC2_rud__rud"], rud, 2, True)  # at -|dr|
        self._rud = [float(v) for v in rud.reshape(-1)]
        self._npos = pos.size

    def _build_rotary(self, t: dict[str, NDArray[np.float64]]) -> None:
        self._rot: list[tuple[list[float], list[float]]] = []
        for name, axis in (("dC3_p", "phat"), ("dC3_r", "rhat")):
            data = self._on_alpha(t[f"{name}__data"], t[f"{name}__alpha"])  # (na, nrate, 3)
            rates = [float(v) for v in t[f"{name}__{axis}"]]
            self._rot.append((rates, [float(v) for v in data.reshape(-1)]))

    def packed(self) -> dict[str, NDArray[np.float64]]:
        """The fine-grid tables as flat float arrays (for the compiled fast path)."""
        (prates, ptab), (rrates, rtab) = self._rot
        return {"base": np.array(self._base), "ele": np.array(self._ele),
                "ail": np.array(self._ail), "rud": np.array(self._rud),
                "prates": np.array(prates), "ptab": np.array(ptab),
                "rrates": np.array(rrates), "rtab": np.array(rtab),
                "dims": np.array([self._na, self._nb, self._nd, self._npos], dtype=np.float64)}

    # ------------------------------------------------------------------ evaluation
    def coefficients(self, alpha: float, beta: float, phat: float, qhat: float, rhat: float,
                     de: float, da: float, dr: float) -> tuple[float, float, float, float,
                                                                  float, float]:
        """Stability-axis [CD, CY, CL, Cl, Cm, Cn] at α, β [rad], rates, deflections [rad].

        α and β beyond the tables' range read the edge of the tables (clamped); a non-finite α
        or β is a ValueError naming both (there is no table value for it).
        """
        if not (math.isfinite(alpha) and math.isfinite(beta)):
            raise ValueError(f"aerodynamic lookup needs finite alpha and beta, got "
                             f"alpha={alpha!r} rad, beta={beta!r} rad (a departed or "
                             f"non-finite airframe state)")
        fa = (alpha / _DEG - _ALPHA_MIN_DEG) / _ALPHA_STEP_DEG
        fa = 0.0 if fa < 0.0 else (self._na - 1.0 if fa > self._na - 1.0 else fa)  # edge beyond
        ia = min(int(fa), self._na - 2)  # the last cell holds the last node (t = 1)
        ta = fa - ia
        fb = (beta / _DEG - _BETA_MIN_DEG) / _BETA_STEP_DEG
        fb = 0.0 if fb < 0.0 else (self._nb - 1.0 if fb > self._nb - 1.0 else fb)  # edge beyond
        ib = min(int(fb), self._nb - 2)  # the last cell holds the last node (t = 1)
        tb = fb - ib
        cd, cy, cl, cll, cm, cn = self._base_lookup(ia, ta, ib, tb)
        dcd, dcl, dcm = self._elevator_lookup(ia, ta, de)
        cd += dcd
        cl += dcl
        alpha_c = (_ALPHA_MIN_DEG + (ia + ta) * _ALPHA_STEP_DEG) * _DEG  # α held at the grid edge
        cm += dcm + self.dcm_alpha * (alpha_c - self.alpha_ref) + self.cmq * qhat
        if da != 0.0:
            cll += self._aileron_lookup(ia, ta, ib, tb, da)
        if dr != 0.0:
            dcy, dcn = self._rudder_lookup(ia, ta, fb, dr)
            cy += dcy
            cn += dcn
        if phat != 0.0:
            pcy, pcl, pcn = self._rotary_lookup(0, ia, ta, phat)
            cy += pcy
            cll += pcl
            cn += pcn
        if rhat != 0.0:
            rcy, rcl, rcn = self._rotary_lookup(1, ia, ta, rhat)
            cy += rcy
            cll += rcl
            cn += rcn
        return cd, cy, cl, cll, cm, cn

    def _base_lookup(self, ia: int, ta: float, ib: int,
                     tb: float) -> tuple[float, float, float, float, float, float]:
        b = self._base
        i00 = (ia * self._nb + ib) * 6
        i10 = i00 + self._nb * 6
        w00, w01 = (1.0 - ta) * (1.0 - tb), (1.0 - ta) * tb
        w10, w11 = ta * (1.0 - tb), ta * tb
        return (w00 * b[i00] + w01 * b[i00 + 6] + w10 * b[i10] + w11 * b[i10 + 6],
                w00 * b[i00 + 1] + w01 * b[i00 + 7] + w10 * b[i10 + 1] + w11 * b[i10 + 7],
                w00 * b[i00 + 2] + w01 * b[i00 + 8] + w10 * b[i10 + 2] + w11 * b[i10 + 8],
                w00 * b[i00 + 3] + w01 * b[i00 + 9] + w10 * b[i10 + 3] + w11 * b[i10 + 9],
                w00 * b[i00 + 4] + w01 * b[i00 + 10] + w10 * b[i10 + 4] + w11 * b[i10 + 10],
                w00 * b[i00 + 5] + w01 * b[i00 + 11] + w10 * b[i10 + 5] + w11 * b[i10 + 11])

    def _defl_index(self, defl: float) -> tuple[int, float]:
        fd = (defl / _DEG - _DEFL_MIN_DEG) / _DEFL_STEP_DEG
        idx = min(max(int(fd), 0), self._nd - 2)
        return idx, fd - idx

    def _elevator_lookup(self, ia: int, ta: float, de: float) -> tuple[float, float, float]:
        e = self._ele
        idx, td = self._defl_index(de)
        i00 = (ia * self._nd + idx) * 3
        i10 = i00 + self._nd * 3
        w00, w01 = (1.0 - ta) * (1.0 - td), (1.0 - ta) * td
        w10, w11 = ta * (1.0 - td), ta * td
        return (w00 * e[i00] + w01 * e[i00 + 3] + w10 * e[i10] + w11 * e[i10 + 3],
                w00 * e[i00 + 1] + w01 * e[i00 + 4] + w10 * e[i10 + 1] + w11 * e[i10 + 4],
                w00 * e[i00 + 2] + w01 * e[i00 + 5] + w10 * e[i10 + 2] + w11 * e[i10 + 5])

    def _abd(self, table: list[float], ncoef: int, ia: int, ta: float, ib: int, tb: float,
             mag_deg: float, k: int) -> float:
        """Trilinear lookup of coefficient ``k`` on (α, β, |δ|) tables."""
        fd = mag_deg / _DEFL_STEP_DEG
        idx = min(int(fd), self._npos - 2)
        td = fd - idx
        total = 0.0
        for da_, wa in ((0, 1.0 - ta), (1, ta)):
            for db_, wb in ((0, 1.0 - tb), (1, tb)):
                base = (((ia + da_) * self._nb + ib + db_) * self._npos + idx) * ncoef + k
                total += wa * wb * ((1.0 - td) * table[base] + td * table[base + ncoef])
        return total

    def _aileron_lookup(self, ia: int, ta: float, ib: int, tb: float, da: float) -> float:
        if da > 0.0:
            return self._abd(self._ail, 1, ia, ta, ib, tb, da / _DEG, 0)
        # mirror: dCl(α, β, −|δa|) = −dCl(α, −β, |δa|)
        ibm, tbm = self._mirror_beta(ib, tb)
        return -self._abd(self._ail, 1, ia, ta, ibm, tbm, -da / _DEG, 0)

    def _mirror_beta(self, ib: int, tb: float) -> tuple[int, float]:
        fb = (self._nb - 1) - (ib + tb)
        i = min(int(fb), self._nb - 2)
        return i, fb - i

    def _rudder_lookup(self, ia: int, ta: float, fb: float, dr: float) -> tuple[float, float]:
        ib = min(int(fb), self._nb - 2)
        tb = fb - ib
        if dr < 0.0:
            return (self._abd(self._rud, 2, ia, ta, ib, tb, -dr / _DEG, 0),
                    self._abd(self._rud, 2, ia, ta, ib, tb, -dr / _DEG, 1))
        ibm, tbm = self._mirror_beta(ib, tb)
        return (-self._abd(self._rud, 2, ia, ta, ibm, tbm, dr / _DEG, 0),
                -self._abd(self._rud, 2, ia, ta, ibm, tbm, dr / _DEG, 1))

    def _rotary_lookup(self, which: int, ia: int, ta: float,
                       rate: float) -> tuple[float, float, float]:
        rates, table = self._rot[which]
        mag = -rate if rate < 0.0 else rate
        n = len(rates)
        j = min(max(bisect.bisect_right(rates, mag) - 1, 0), n - 2)
        tr = (mag - rates[j]) / (rates[j + 1] - rates[j])
        i0 = (ia * n + j) * 3
        i1 = i0 + n * 3
        out = []
        for k in range(3):
            lo = (1.0 - ta) * table[i0 + k] + ta * table[i1 + k]
            hi = (1.0 - ta) * table[i0 + 3 + k] + ta * table[i1 + 3 + k]
            out.append(lo + tr * (hi - lo))
        sign = -1.0 if rate < 0.0 else 1.0
        return sign * out[0], sign * out[1], sign * out[2]
