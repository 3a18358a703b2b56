"""s-plane geometry shared by the static report and the Rerun sink (pure numpy).

- :func:`second_order_poles`: the roots of s^2 + 2 zeta omega_n s + omega_n^2 (upper and lower;
  a real pair when zeta >= 1);
- :func:`sigma_ellipse`: the +-2 sigma ellipse of a 2-D Gaussian (mean, cov);
- :func:`threshold_outline`: the closed (zeta, omega_n) outline of the target's threshold box;
- :data:`ROLES` and :data:`ROLE_COLORS`: the maneuver roles and their colours (8-bit RGB);
- :func:`zeta_wn_index`: where zeta and omega_n sit in a metric-name tuple.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ROLES", "ROLE_COLORS", "N_SIGMA", "ZETA_NAMES", "OMEGA_NAMES",
           "second_order_poles", "sigma_ellipse", "threshold_outline", "zeta_wn_index"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: The maneuver roles, in display order.
ROLES: tuple[str, ...] = ("baseline", "perturbation", "update")
#: Colour of each role (8-bit RGB).
ROLE_COLORS: dict[str, tuple[int, int, int]] = {
    "baseline": (31, 119, 180),
    "perturbation": (255, 127, 14),
    "update": (44, 160, 44),
}
#: Half-width of every uncertainty band and ellipse drawn [sigma].
N_SIGMA = 2.0
ZETA_NAMES = ("zeta",)
OMEGA_NAMES = ("omega_n_rad_s", "omega_n")


def second_order_poles(zeta: ArrayLike, omega_n: ArrayLike) -> tuple[ComplexArray, ComplexArray]:
    """Upper (Im >= 0) and lower roots of s^2 + 2 zeta omega_n s + omega_n^2 [rad/s]."""
    z = np.asarray(zeta, dtype=np.float64)
    w = np.asarray(omega_n, dtype=np.float64)
    root: ComplexArray = np.sqrt(z.astype(np.complex128) ** 2 - 1.0)
    root = np.where(root.imag < 0.0, -root, root)
    upper = (w * (-z + root)).astype(np.complex128)
    lower = (w * (-z - root)).astype(np.complex128)
    return upper, lower


def sigma_ellipse(mean: ArrayLike, cov: ArrayLike, n: int = 48,
                  n_sigma: float = N_SIGMA) -> FloatArray:
    """Points (n, 2) on the +-``n_sigma`` ellipse of a 2-D Gaussian (mean, cov)."""
    m = np.asarray(mean, dtype=np.float64)
    c = np.asarray(cov, dtype=np.float64)
    vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
    scale = vecs * np.sqrt(np.clip(vals, 0.0, None))
    phi = np.linspace(0.0, 2.0 * np.pi, n)
    unit = np.vstack([np.cos(phi), np.sin(phi)])
    contour: FloatArray = m[:, None] + n_sigma * (scale @ unit)
    return contour.T


def threshold_outline(zeta: float, omega_n: float, thr_zeta: float, thr_omega: float,
                      n: int) -> tuple[FloatArray, FloatArray]:
    """(zeta, omega_n) along the closed outline of zeta within +-thr_zeta and omega_n within
    +-thr_omega of the target (4 n points, counter-clockwise in (zeta, omega_n))."""
    z = np.linspace(zeta * (1 - thr_zeta), zeta * (1 + thr_zeta), n)
    w = np.linspace(omega_n * (1 - thr_omega), omega_n * (1 + thr_omega), n)
    zz = np.concatenate([z, np.full(n, z[-1]), z[::-1], np.full(n, z[0])])
    ww = np.concatenate([np.full(n, w[0]), w, np.full(n, w[-1]), w[::-1]])
    return zz, ww


def zeta_wn_index(names: Sequence[str]) -> tuple[int, int] | None:
    """Indices of zeta and omega_n in ``names`` (None unless both are there)."""
    iz = next((i for i, n in enumerate(names) if n in ZETA_NAMES), None)
    iw = next((i for i, n in enumerate(names) if n in OMEGA_NAMES), None)
    return None if iz is None or iw is None else (iz, iw)
