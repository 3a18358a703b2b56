"""What the Rerun sink logs, without rerun: entity paths, timelines, colours, the layout, and
the s-plane geometry rows (pure numpy, tested without the viewer bindings).

The s-plane is drawn in a 2-D spatial view, whose y axis points down. Positions are therefore
``[Re s, -Im s]`` [rad/s], so that the imaginary axis points up on screen: a pole at
``s = -3 + 4j`` is stored as ``[-3, -4]`` (see :func:`splane_xy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundtune.core.metrics import step_overshoot
from groundtune.errors import GroundtuneError
from groundtune.viz.splane import (
    N_SIGMA,
    OMEGA_NAMES,
    ROLE_COLORS,
    ROLES,
    ZETA_NAMES,
    second_order_poles,
    sigma_ellipse,
    threshold_outline,
)

__all__ = [
    "IdentificationLike", "SinkLayout", "SinkUsageError", "splane_xy", "maneuver_poles_path",
    "maneuver_sigma_path", "signal_path", "path_part", "threshold_strips", "metric_targets",
    "pole_contours", "band", "ROLES", "ROLE_COLORS", "TIMELINE_VEHICLE", "TIMELINE_MANEUVER",
    "ENTITY_SPLANE", "ENTITY_OPEN_LOOP", "ENTITY_TARGET_POLES", "ENTITY_THRESHOLD",
    "ENTITY_NOMINAL_PATH", "ENTITY_LIVE_POLES", "ENTITY_AXES", "ENTITY_LEGEND",
    "ENTITY_SIGNALS", "ENTITY_THETA", "ENTITY_DELAY", "ENTITY_METRICS", "ENTITY_GAINS",
    "SIGNALS", "BAND_NAMES", "OPEN_LOOP_COLOR", "TARGET_COLOR", "LIVE_COLOR", "AXIS_COLOR",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Color = tuple[int, int, int]

# --- timelines ---------------------------------------------------------------------------
TIMELINE_VEHICLE = "vehicle_time"  # duration since vehicle boot [s]
TIMELINE_MANEUVER = "maneuver"  # sequence: the maneuver number

# --- entity paths --------------------------------------------------------------------------
ENTITY_SPLANE = "/splane"  # origin of the s-plane view; positions [Re, -Im] in rad/s
ENTITY_AXES = "/splane/axes"  # real and imaginary axes, ticks every 2 rad/s
ENTITY_LEGEND = "/splane/legend"  # one coloured, labelled point per role
ENTITY_OPEN_LOOP = "/splane/open_loop"  # open-loop poles (static)
ENTITY_TARGET_POLES = "/splane/target/poles"  # target poles from (zeta_d, omega_n_d) (static)
ENTITY_THRESHOLD = "/splane/target/threshold"  # zeta and omega_n within +-threshold (static)
ENTITY_NOMINAL_PATH = "/splane/nominal_path"  # path through successive baseline/update poles
ENTITY_LIVE_POLES = "/splane/live"  # poles of the running recursive estimate
MANEUVER_FMT = "/splane/{role}/m{index:02d}"  # + "/poles" (Points2D), "/sigma2" (LineStrips2D)
ENTITY_SIGNALS = "/timeseries"  # + "/<signal>/m<NN>", per maneuver on vehicle time
ENTITY_THETA = "/estimates/theta"  # + "/<name>": [theta, theta-2s, theta+2s]
ENTITY_DELAY = "/estimates/delay/tau_ms"  # [tau, tau-2s, tau+2s] in milliseconds
ENTITY_METRICS = "/metrics"  # + "/<name>/estimate", "/<name>/target", "/<name>/live"
ENTITY_GAINS = "/gains"  # + "/<name>": [k, k-2s, k+2s]

OPEN_LOOP_COLOR: Color = (150, 150, 150)
TARGET_COLOR: Color = (214, 39, 40)
LIVE_COLOR: Color = (240, 240, 240)
AXIS_COLOR: Color = (90, 90, 90)

# (entity name, record field, scale to display unit, view title)
SIGNALS: tuple[tuple[str, str, float, str], ...] = (
    ("alpha_deg", "alpha_rad", float(np.degrees(1.0)), "α [deg]"),
    ("q_deg_s", "q_rad_s", float(np.degrees(1.0)), "q [deg/s]"),
    ("az_g", "az_g", 1.0, "a_z [g]"),
    ("eta_deg", "eta_rad", float(np.degrees(1.0)), "stick η [deg of elevator]"),
    ("delta_deg", "delta_rad", float(np.degrees(1.0)), "elevator δ [deg]"),
)
BAND_NAMES = ["estimate", "-2σ", "+2σ"]


class SinkUsageError(GroundtuneError, ValueError):
    """The sink was called wrongly: unknown role, not opened, mismatched names and values."""


# --- what the sink reads from an identification (structural; see core.identify) -------------
class DelayLike(Protocol):
    @property
    def tau_s(self) -> float: ...
    @property
    def se_s(self) -> float: ...


class LoesLike(Protocol):
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def theta(self) -> ArrayLike: ...
    @property
    def cov(self) -> ArrayLike: ...
    @property
    def poles(self) -> ArrayLike: ...


class MetricsLike(Protocol):
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def values(self) -> ArrayLike: ...
    @property
    def cov(self) -> ArrayLike: ...


class IdentificationLike(Protocol):
    """The fields of ``core.identify.Identification`` the sink uses (gamma = [zeta, omega_n])."""

    @property
    def delay(self) -> DelayLike: ...
    @property
    def loes(self) -> LoesLike: ...
    @property
    def metrics(self) -> MetricsLike: ...


@dataclass(frozen=True)
class SinkLayout:
    """Names and scale the blueprint is declared with (one view per name).

    Attributes
    ----------
    theta_names : LOES parameter names, as ``Identification.loes.names``.
    metric_names : metric names, as ``Identification.metrics.names`` (gamma = [zeta, omega_n]).
    gain_names : gain names, as passed to :meth:`RerunSink.log_gains`.
    splane_extent_rad_s : half-height of the visible s-plane [rad/s].
    target : (zeta, omega_n [rad/s], threshold) when known at open: adds a zoomed view of the
        target region.
    """

    theta_names: tuple[str, ...] = ("L_alpha", "L_q", "L_eta", "M_alpha", "M_q", "M_eta")
    metric_names: tuple[str, ...] = ("zeta", "omega_n_rad_s")
    gain_names: tuple[str, ...] = ("k_alpha", "k_q")
    splane_extent_rad_s: float = 10.0
    target: tuple[float, float, float] | None = None


# --- pure helpers --------------------------------------------------------------------------
def splane_xy(poles: ArrayLike) -> FloatArray:
    """View positions ``[Re s, -Im s]`` [rad/s] of s-plane points (the 2-D view's y is down).

    Parameters
    ----------
    poles : complex array of shape (n,) [rad/s].

    Returns
    -------
    (n, 2) float array.
    """
    s = np.atleast_1d(np.asarray(poles, dtype=np.complex128))
    return np.column_stack([s.real, -s.imag]).astype(np.float64)


def threshold_strips(
    zeta: float, omega_n: float, threshold: float, n: int = 24
) -> list[FloatArray]:
    """Closed outlines, upper and lower, of ζ, ωn within ±threshold, plus inner arcs as shading."""
    zz, ww = threshold_outline(zeta, omega_n, threshold, threshold, n)
    z = zz[:n]
    w_lo, w_hi = omega_n * (1 - threshold), omega_n * (1 + threshold)
    up, low = second_order_poles(zz, ww)
    strips = [splane_xy(up), splane_xy(low)]
    for w_arc in np.linspace(w_lo, w_hi, 7)[1:-1]:
        arc_up, arc_low = second_order_poles(z, np.full(n, w_arc))
        strips += [splane_xy(arc_up), splane_xy(arc_low)]
    return strips


def metric_targets(zeta: float, omega_n: float, threshold: float) -> dict[str, FloatArray]:
    """Target rows per metric name of every set in ``core.metrics.METRIC_SETS``.

    ζ and ωn get [target, target·(1-threshold), target·(1+threshold)]; the other sets, whose
    threshold is not defined in their own units, get [target] only.
    """
    upper, _ = second_order_poles(zeta, omega_n)
    rows = {
        name: np.array([zeta, zeta * (1 - threshold), zeta * (1 + threshold)])
        for name in ZETA_NAMES
    }
    rows.update(
        {
            name: np.array([omega_n, omega_n * (1 - threshold), omega_n * (1 + threshold)])
            for name in OMEGA_NAMES
        }
    )
    rows["pole_real_rad_s"] = np.array([float(upper.real)])
    rows["pole_imag_rad_s"] = np.array([float(upper.imag)])
    rows["settling_time_s"] = np.array([4.0 / (zeta * omega_n)])
    rows["overshoot"] = np.array([step_overshoot(zeta)])
    return rows


def pole_contours(names: tuple[str, ...], values: FloatArray, cov: FloatArray) -> list[FloatArray]:
    """±2σ contours of γ mapped to the s-plane, upper and lower; [] when γ has no pole map.

    γ = [ζ, ωn] is mapped through the second-order roots; γ = [Re, Im] of the upper pole is the
    ellipse itself (mirrored for the lower pole); other metric sets draw no contour.
    """
    if len(names) < 2 or values.size < 2 or not np.all(np.isfinite(cov[:2, :2])):
        return []
    contour = sigma_ellipse(values[:2], cov[:2, :2])
    if names[0] in ZETA_NAMES and names[1] in OMEGA_NAMES:
        up, low = second_order_poles(contour[:, 0], np.clip(contour[:, 1], 0.0, None))
    elif names[:2] == ("pole_real_rad_s", "pole_imag_rad_s"):
        up = contour[:, 0] + 1j * contour[:, 1]
        low = np.conj(up)
    else:
        return []
    return [splane_xy(up), splane_xy(low)]


def band(values: ArrayLike, cov_or_sigma: ArrayLike) -> FloatArray:
    """Rows [x, x-2σ, x+2σ] for each value, from a covariance matrix or a vector of σ."""
    x = np.atleast_1d(np.asarray(values, dtype=np.float64))
    c = np.asarray(cov_or_sigma, dtype=np.float64)
    sigma = np.sqrt(np.clip(np.diag(c), 0.0, None)) if c.ndim == 2 else np.atleast_1d(c)
    if sigma.shape != x.shape:
        raise SinkUsageError(f"{x.size} values but uncertainty of shape {c.shape}")
    return np.column_stack([x, x - N_SIGMA * sigma, x + N_SIGMA * sigma])


def path_part(name: str) -> str:
    """An entity-path-safe version of a parameter name (letters, digits, underscore)."""
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)


def maneuver_poles_path(role: str, index: int) -> str:
    """Entity of the closed-loop poles of maneuver ``index`` flown as ``role``."""
    return MANEUVER_FMT.format(role=role, index=index) + "/poles"


def maneuver_sigma_path(role: str, index: int) -> str:
    """Entity of the ±2σ contours (from R) around the poles of one maneuver."""
    return MANEUVER_FMT.format(role=role, index=index) + "/sigma2"


def signal_path(signal: str, index: int) -> str:
    """Entity of one measured signal (see :data:`SIGNALS`) of maneuver ``index``."""
    return f"{ENTITY_SIGNALS}/{signal}/m{index:02d}"
