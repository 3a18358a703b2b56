"""The frequency grid of a record and its log-frequency quadrature (:mod:`.freqresp`).

**Grid.** The excited frequencies: the multisine's harmonics when they are given
(``excited_hz``), else the record harmonics ``k / T`` inside the band (independent bins for
white noise; a sweep or a pilot's input excites them all). Frequencies must lie below the
Nyquist frequency of the median sample interval.

**Log-frequency weights.** ``log_weights`` gives each grid point its share of log-frequency
(its cell in ``ln f``, clipped to the domain the truth's equally weighted log-spaced grid
covers), so that a fit over the excited frequencies approximates the truth's fixed grid over
the band. The record-harmonic grid includes one harmonic beyond each band edge so that the
domain's ends are covered (noise-free, the edge alone moved zeta by 2 %).
:func:`truth_grid_projection` is the other quadrature, a spline from the grid to the truth's
own log-spaced points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import interpolate

from groundtune.core.fourier import harmonic_grid
from groundtune.errors import DataError

__all__ = ["TRUTH_POINTS", "MIN_POINTS", "log_weights", "truth_grid_projection",
           "excitation_grid"]

FloatArray = NDArray[np.float64]

TRUTH_POINTS = 40  # the truth's log-spaced grid over the band (sitl_bridge.truth)
MIN_POINTS = 6  # fewest excited frequencies in the band for a record


def log_weights(freq_hz: FloatArray, band_hz: tuple[float, float] | None = None) -> FloatArray:
    """Share of log-frequency of each (ascending) grid point.

    Each point owns its cell in ``ln f`` (edges at the geometric midpoints), clipped to the
    truth's domain: :data:`TRUTH_POINTS` equally weighted log-spaced points over the band
    cover ``[ln f_min - h/2, ln f_max + h/2]``, ``h = ln(f_max / f_min) / (TRUTH_POINTS - 1)``.
    A point outside that domain gets 0. Without a band the domain is the grid's own span.
    """
    lf = np.log(np.asarray(freq_hz, dtype=np.float64))
    if lf.size < 2:
        return np.ones_like(lf)
    if band_hz is None:
        lo, hi = lf[0], lf[-1]
    else:
        h = np.log(band_hz[1] / band_hz[0]) / (TRUTH_POINTS - 1)
        lo, hi = np.log(band_hz[0]) - 0.5 * h, np.log(band_hz[1]) + 0.5 * h
    edges = np.concatenate([[-np.inf], 0.5 * (lf[1:] + lf[:-1]), [np.inf]])
    return np.asarray(np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None))


def truth_grid_projection(freq_hz: FloatArray, band_hz: tuple[float, float]) -> FloatArray:
    """(TRUTH_POINTS, M) the not-a-knot cubic spline in ``ln f`` from the grid to the truth's grid.

    ``P @ r`` is a smooth residual ``r`` given at the (ascending) grid points, interpolated to
    the truth's :data:`TRUTH_POINTS` log-spaced points over the band, each scaled by the root
    of its share of log-frequency ``h = ln(f_max / f_min) / (TRUTH_POINTS - 1)``; so
    ``|P r|^2`` approximates the truth's cost over the band from the excited frequencies. It
    is linear in ``r`` (a quadrature rule). Unlike the cells of :func:`log_weights` it does not
    give the sparse record harmonics at the band's low edge, where the LOES misfit of the
    phugoid's influence changes fastest, one cell each (noise-free, the exact response on the
    harmonics of an 11-s record moved zeta by +1.1 % at the paper gains; this rule: < 0.1 %).
    """
    lf = np.log(np.asarray(freq_hz, dtype=np.float64))
    target = np.log(np.geomspace(band_hz[0], band_hz[1], TRUTH_POINTS))
    spline = interpolate.CubicSpline(lf, np.eye(lf.size), axis=0)
    h = np.log(band_hz[1] / band_hz[0]) / (TRUTH_POINTS - 1)
    return np.asarray(np.sqrt(h) * spline(target), dtype=np.float64)


def excitation_grid(duration_s: float, band_hz: tuple[float, float],
                    excited_hz: tuple[float, ...] | None = None) -> tuple[FloatArray, bool]:
    """The grid (see the module docstring) and whether it is the record harmonics ``k / T``."""
    f_min, f_max = band_hz
    if excited_hz is not None:
        f = np.array(sorted(v for v in excited_hz if f_min - 1e-9 <= v <= f_max + 1e-9))
        on_harmonics = bool(np.allclose(f * duration_s, np.round(f * duration_s), atol=1e-6))
    else:  # the record harmonics covering the band, one beyond each edge
        f = harmonic_grid(max(f_min - 1.0 / duration_s, 1e-9), f_max + 1.0 / duration_s,
                          duration_s)
        on_harmonics = True
    if f.size < MIN_POINTS:
        raise DataError(
            f"{f.size} excited frequencies in the band [{f_min:g}, {f_max:g}] Hz for a record of "
            f"{duration_s:.3g} s; need >= {MIN_POINTS} (a longer record or a wider band)")
    return np.asarray(f, dtype=np.float64), on_harmonics
