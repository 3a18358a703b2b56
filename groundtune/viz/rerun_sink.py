# rerun_sink.py - the Rerun live view of a tuning session
"""Rerun live view of a tuning session: pole migration on the s-plane, signals and estimates.

This is the only module of groundtune that imports ``rerun``, and it does so lazily, inside
:meth:`RerunSink.open`, so importing groundtune never loads the viewer bindings. The tuning app
calls one method per event (open loop known, targets set, maneuver identified, gains written,
live estimate updated); every method logs to one explicit ``RecordingStream``.

Entity paths are the module constants below (``ENTITY_*`` and the ``*_path`` helpers); the
blueprint is declared once, by :func:`session_blueprint`. Two timelines are set:
``vehicle_time`` (duration since boot [s]; the default in the viewer) and ``maneuver``
(sequence, the maneuver number).

The s-plane is drawn in a 2-D spatial view, whose y axis points down. Positions are therefore
logged as ``[Re s, -Im s]`` [rad/s], so that the imaginary axis points up on screen: a pole at
``s = -3 + 4j`` is stored as ``[-3, -4]`` (see :func:`splane_xy`).

Headless use: nothing opens a window unless ``spawn_viewer=True``; set ``RERUN_ANALYTICS=0``
(done here with ``os.environ.setdefault`` before rerun is imported).
"""

from __future__ import annotations

import os
import subprocess
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol
from urllib.parse import quote

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import GroundtuneError
from groundtune.viz.web_viewer import rerun_executable, start_web_server, stop_web_server

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

__all__ = [
    "RerunSink",
    "IdentificationLike",
    "SinkLayout",
    "SinkUsageError",
    "session_blueprint",
    "splane_xy",
    "maneuver_poles_path",
    "maneuver_sigma_path",
    "signal_path",
    "start_web_server",
    "stop_web_server",
    "rerun_executable",
    "ROLES",
    "ROLE_COLORS",
    "TIMELINE_VEHICLE",
    "TIMELINE_MANEUVER",
    "ENTITY_SPLANE",
    "ENTITY_OPEN_LOOP",
    "ENTITY_TARGET_POLES",
    "ENTITY_THRESHOLD",
    "ENTITY_NOMINAL_PATH",
    "ENTITY_LIVE_POLES",
    "ENTITY_AXES",
    "ENTITY_LEGEND",
    "ENTITY_SIGNALS",
    "ENTITY_THETA",
    "ENTITY_DELAY",
    "ENTITY_METRICS",
    "ENTITY_GAINS",
    "SIGNALS",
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
_MANEUVER_FMT = "/splane/{role}/m{index:02d}"  # + "/poles" (Points2D), "/sigma2" (LineStrips2D)
ENTITY_SIGNALS = "/timeseries"  # + "/<signal>/m<NN>", per maneuver on vehicle time
ENTITY_THETA = "/estimates/theta"  # + "/<name>": [theta, theta-2s, theta+2s]
ENTITY_DELAY = "/estimates/delay/tau_ms"  # [tau, tau-2s, tau+2s] in milliseconds
ENTITY_METRICS = "/metrics"  # + "/<name>/estimate", "/<name>/target", "/<name>/live"
ENTITY_GAINS = "/gains"  # + "/<name>": [k, k-2s, k+2s]

ROLES: tuple[str, ...] = ("baseline", "perturbation", "update")
ROLE_COLORS: dict[str, Color] = {
    "baseline": (31, 119, 180),
    "perturbation": (255, 127, 14),
    "update": (44, 160, 44),
}
_OPEN_LOOP_COLOR: Color = (150, 150, 150)
_TARGET_COLOR: Color = (214, 39, 40)
_LIVE_COLOR: Color = (240, 240, 240)
_AXIS_COLOR: Color = (90, 90, 90)

# (entity name, record field, scale to display unit, view title)
SIGNALS: tuple[tuple[str, str, float, str], ...] = (
    ("alpha_deg", "alpha_rad", float(np.degrees(1.0)), "α [deg]"),
    ("q_deg_s", "q_rad_s", float(np.degrees(1.0)), "q [deg/s]"),
    ("az_g", "az_g", 1.0, "a_z [g]"),
    ("eta_deg", "eta_rad", float(np.degrees(1.0)), "stick η [deg of elevator]"),
    ("delta_deg", "delta_rad", float(np.degrees(1.0)), "elevator δ [deg]"),
)
_BAND_NAMES = ["estimate", "-2σ", "+2σ"]
_ZETA_NAMES = ("zeta",)
_OMEGA_NAMES = ("omega_n_rad_s", "omega_n")
_N_SIGMA = 2.0


class SinkUsageError(GroundtuneError, ValueError):
    """The sink was called wrongly: unknown role, not opened, mismatched names and values."""


# --- what the sink reads from an identification (structural; see core.identify) -------------
class _DelayLike(Protocol):
    @property
    def tau_s(self) -> float: ...
    @property
    def se_s(self) -> float: ...


class _LoesLike(Protocol):
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def theta(self) -> ArrayLike: ...
    @property
    def cov(self) -> ArrayLike: ...
    @property
    def poles(self) -> ArrayLike: ...


class _MetricsLike(Protocol):
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def values(self) -> ArrayLike: ...
    @property
    def cov(self) -> ArrayLike: ...


class IdentificationLike(Protocol):
    """The fields of ``core.identify.Identification`` the sink uses (gamma = [zeta, omega_n])."""

    @property
    def delay(self) -> _DelayLike: ...
    @property
    def loes(self) -> _LoesLike: ...
    @property
    def metrics(self) -> _MetricsLike: ...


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


def _second_order_poles(zeta: ArrayLike, omega_n: ArrayLike) -> tuple[ComplexArray, ComplexArray]:
    """Upper and lower roots of s² + 2ζωn s + ωn² [rad/s] (real pair when ζ ≥ 1)."""
    z = np.asarray(zeta, dtype=np.float64)
    w = np.asarray(omega_n, dtype=np.float64)
    root: ComplexArray = np.sqrt(z.astype(np.complex128) ** 2 - 1.0)
    root = np.where(root.imag < 0.0, -root, root)
    upper = (w * (-z + root)).astype(np.complex128)
    lower = (w * (-z - root)).astype(np.complex128)
    return upper, lower


def _sigma_contour(mean: FloatArray, cov: FloatArray, n: int = 48) -> FloatArray:
    """Points (n, 2) on the ±2σ ellipse of a 2-D Gaussian (mean, cov)."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    scale = vecs * np.sqrt(np.clip(vals, 0.0, None))
    phi = np.linspace(0.0, 2.0 * np.pi, n)
    unit = np.vstack([np.cos(phi), np.sin(phi)])
    contour: FloatArray = mean[:, None] + _N_SIGMA * (scale @ unit)
    return contour.T


def _threshold_strips(
    zeta: float, omega_n: float, threshold: float, n: int = 24
) -> list[FloatArray]:
    """Closed outlines, upper and lower, of ζ, ωn within ±threshold, plus inner arcs as shading."""
    z = np.linspace(zeta * (1 - threshold), zeta * (1 + threshold), n)
    w_lo, w_hi = omega_n * (1 - threshold), omega_n * (1 + threshold)
    w = np.linspace(w_lo, w_hi, n)
    zz = np.concatenate([z, np.full(n, z[-1]), z[::-1], np.full(n, z[0])])
    ww = np.concatenate([np.full(n, w_lo), w, np.full(n, w_hi), w[::-1]])
    up, low = _second_order_poles(zz, ww)
    strips = [splane_xy(up), splane_xy(low)]
    for w_arc in np.linspace(w_lo, w_hi, 7)[1:-1]:
        arc_up, arc_low = _second_order_poles(z, np.full(n, w_arc))
        strips += [splane_xy(arc_up), splane_xy(arc_low)]
    return strips


def _metric_targets(zeta: float, omega_n: float, threshold: float) -> dict[str, FloatArray]:
    """Target rows per metric name of every set in ``core.metrics.METRIC_SETS``.

    ζ and ωn get [target, target·(1-threshold), target·(1+threshold)]; the other sets, whose
    threshold is not defined in their own units, get [target] only.
    """
    upper, _ = _second_order_poles(zeta, omega_n)
    rows = {
        name: np.array([zeta, zeta * (1 - threshold), zeta * (1 + threshold)])
        for name in _ZETA_NAMES
    }
    rows.update(
        {
            name: np.array([omega_n, omega_n * (1 - threshold), omega_n * (1 + threshold)])
            for name in _OMEGA_NAMES
        }
    )
    rows["pole_real_rad_s"] = np.array([float(upper.real)])
    rows["pole_imag_rad_s"] = np.array([float(upper.imag)])
    rows["settling_time_s"] = np.array([4.0 / (zeta * omega_n)])
    overshoot = np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)) if zeta < 1.0 else 0.0
    rows["overshoot"] = np.array([overshoot])
    return rows


def _pole_contours(names: tuple[str, ...], values: FloatArray, cov: FloatArray) -> list[FloatArray]:
    """±2σ contours of γ mapped to the s-plane, upper and lower; [] when γ has no pole map.

    γ = [ζ, ωn] is mapped through the second-order roots; γ = [Re, Im] of the upper pole is the
    ellipse itself (mirrored for the lower pole); other metric sets draw no contour.
    """
    if len(names) < 2 or values.size < 2 or not np.all(np.isfinite(cov[:2, :2])):
        return []
    contour = _sigma_contour(values[:2], cov[:2, :2])
    if names[0] in _ZETA_NAMES and names[1] in _OMEGA_NAMES:
        up, low = _second_order_poles(contour[:, 0], np.clip(contour[:, 1], 0.0, None))
    elif names[:2] == ("pole_real_rad_s", "pole_imag_rad_s"):
        up = contour[:, 0] + 1j * contour[:, 1]
        low = np.conj(up)
    else:
        return []
    return [splane_xy(up), splane_xy(low)]


def _band(values: ArrayLike, cov_or_sigma: ArrayLike) -> FloatArray:
    """Rows [x, x-2σ, x+2σ] for each value, from a covariance matrix or a vector of σ."""
    x = np.atleast_1d(np.asarray(values, dtype=np.float64))
    c = np.asarray(cov_or_sigma, dtype=np.float64)
    sigma = np.sqrt(np.clip(np.diag(c), 0.0, None)) if c.ndim == 2 else np.atleast_1d(c)
    if sigma.shape != x.shape:
        raise SinkUsageError(f"{x.size} values but uncertainty of shape {c.shape}")
    return np.column_stack([x, x - _N_SIGMA * sigma, x + _N_SIGMA * sigma])


def _path_part(name: str) -> str:
    """An entity-path-safe version of a parameter name (letters, digits, underscore)."""
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)


def maneuver_poles_path(role: str, index: int) -> str:
    """Entity of the closed-loop poles of maneuver ``index`` flown as ``role``."""
    return _MANEUVER_FMT.format(role=role, index=index) + "/poles"


def maneuver_sigma_path(role: str, index: int) -> str:
    """Entity of the ±2σ contours (from R) around the poles of one maneuver."""
    return _MANEUVER_FMT.format(role=role, index=index) + "/sigma2"


def signal_path(signal: str, index: int) -> str:
    """Entity of one measured signal (see :data:`SIGNALS`) of maneuver ``index``."""
    return f"{ENTITY_SIGNALS}/{signal}/m{index:02d}"


# --- blueprint -----------------------------------------------------------------------------
def session_blueprint(layout: SinkLayout) -> rrb.Blueprint:
    """The viewer layout: s-plane and metrics | time series, estimates and gains.

    Parameters
    ----------
    layout : names of the parameters, metrics and gains (one view each) and s-plane scale.
    """
    import rerun.blueprint as rrb

    e = layout.splane_extent_rad_s
    splane = rrb.Spatial2DView(
        origin=ENTITY_SPLANE,
        name="s-plane (Re right, Im up) [rad/s]",
        visual_bounds=rrb.VisualBounds2D(x_range=[-1.25 * e, 0.2 * e], y_range=[-e, e]),
    )
    signals = [rrb.TimeSeriesView(origin=f"{ENTITY_SIGNALS}/{s[0]}", name=s[3]) for s in SIGNALS]
    thetas = [
        _history_view(f"{ENTITY_THETA}/{_path_part(n)}", f"{n} ±2σ") for n in layout.theta_names
    ]
    thetas.append(_history_view(ENTITY_DELAY, "τ [ms] ±2σ"))
    metrics = [
        _history_view(f"{ENTITY_METRICS}/{_path_part(n)}", f"{n} ±2σ vs target")
        for n in layout.metric_names
    ]
    gains = [
        _history_view(f"{ENTITY_GAINS}/{_path_part(n)}", f"{n} ±2σ") for n in layout.gain_names
    ]
    bottom = [*_zoom_view(layout), *metrics]
    left = rrb.Vertical(splane, rrb.Horizontal(*bottom, name="Metrics"), row_shares=[0.7, 0.3])
    right = rrb.Vertical(
        rrb.Grid(*signals, grid_columns=2, name="Time series"),
        rrb.Grid(*thetas, grid_columns=4, name="Estimates"),
        rrb.Horizontal(*gains, name="Gains"),
        row_shares=[0.4, 0.35, 0.25],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[0.5, 0.5]),
        rrb.TimePanel(timeline=TIMELINE_VEHICLE, state="collapsed"),
        collapse_panels=True,
    )


def _zoom_view(layout: SinkLayout) -> list[rrb.Spatial2DView]:
    """A second s-plane view centred on the upper target pole ([] when no target is given)."""
    import rerun.blueprint as rrb

    if layout.target is None:
        return []
    zeta, omega_n, threshold = layout.target
    (x, y), half = (
        splane_xy(_second_order_poles(zeta, omega_n)[0])[0],
        max(5 * threshold * omega_n, 0.25),
    )
    bounds = rrb.VisualBounds2D(x_range=[x - half, x + half], y_range=[y - half, y + half])
    return [
        rrb.Spatial2DView(origin=ENTITY_SPLANE, name="target region (zoom)", visual_bounds=bounds)
    ]


def _history_view(origin: str, name: str) -> rrb.TimeSeriesView:
    """A time-series view that always shows the whole session (not a window at the cursor)."""
    import rerun.blueprint as rrb
    from rerun.encodings import TimeRange, TimeRangeBoundary

    whole = TimeRange(start=TimeRangeBoundary.infinite(), end=TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(
        origin=origin,
        name=name,
        axis_x=rrb.TimeAxis(view_range=whole),
        plot_legend=rrb.Corner2D.LeftTop,
    )


# --- the sink ------------------------------------------------------------------------------
@dataclass
class _SessionState:
    """What the sink remembers between calls (targets, nominal path, last vehicle time)."""

    metric_targets: dict[str, FloatArray] = field(default_factory=dict)
    nominal_poles: list[ComplexArray] = field(default_factory=list)
    styled: set[str] = field(default_factory=set)
    last_time_s: float = 0.0


class RerunSink:
    """Log a tuning session to Rerun as it happens.

    Parameters
    ----------
    layout : names the blueprint declares one view for, and the s-plane scale.

    Examples
    --------
    >>> sink = RerunSink()                                   # doctest: +SKIP
    >>> sink.open("groundtune", rrd_path="session.rrd")       # doctest: +SKIP
    >>> sink.log_maneuver(1, "baseline", record, ident)       # doctest: +SKIP
    >>> sink.close()                                         # doctest: +SKIP
    """

    def __init__(self, layout: SinkLayout | None = None) -> None:
        self.layout = layout if layout is not None else SinkLayout()
        self._rr: Any = None
        self._rec: rr.RecordingStream | None = None
        self._state = _SessionState()
        self._server: subprocess.Popen[bytes] | None = None
        self.web_url: str | None = None

    # -- lifecycle ----------------------------------------------------------------------
    def open(
        self,
        application_id: str = "groundtune",
        *,
        rrd_path: str | Path | None = None,
        spawn_viewer: bool = False,
        serve_web: bool = False,
        viewer_port: int = 9876,
        grpc_port: int = 9877,
        web_port: int = 9090,
    ) -> None:
        """Create the recording, attach the sinks asked for, declare the blueprint.

        Parameters
        ----------
        application_id : Rerun application id (groups recordings and blueprints in the viewer).
        rrd_path : write the recording to this .rrd file.
        spawn_viewer : start a native viewer (opens a window) and stream to it.
        serve_web : start ``rerun --serve-web`` bound to 127.0.0.1 (gRPC proxy on ``grpc_port``,
            web viewer on ``web_port``) and stream to it; the URL to open is :attr:`web_url`.
        viewer_port : gRPC port of the native viewer (``spawn_viewer``).
        grpc_port, web_port : TCP ports of the web-viewer server (``serve_web``).

        With no sink asked for, the recording is disabled and every call is a no-op. Opening
        again closes the previous recording and starts a new one (new recording id).
        """
        os.environ.setdefault("RERUN_ANALYTICS", "0")
        import rerun as rr

        self.close()
        self._rr, self._state = rr, _SessionState()
        enabled = rrd_path is not None or spawn_viewer or serve_web
        rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4(), default_enabled=enabled)
        self._rec = rec
        if enabled:
            ports = (viewer_port, grpc_port, web_port)
            sinks = self._make_sinks(rrd_path, spawn_viewer, serve_web, ports)
            rec.set_sinks(*sinks, default_blueprint=session_blueprint(self.layout))
        self._log_static_axes()

    def _make_sinks(
        self, rrd_path: str | Path | None, spawn: bool, serve: bool, ports: tuple[int, int, int]
    ) -> list[Any]:
        """The rerun sinks for a file, a spawned native viewer and a localhost web viewer."""
        rr, sinks = self._rr, []
        viewer_port, grpc_port, web_port = ports
        if rrd_path is not None:
            sinks.append(rr.FileSink(str(rrd_path)))
        if spawn:
            rr.spawn(port=viewer_port, connect=False, hide_welcome_screen=True)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{viewer_port}/proxy"))
        if serve:
            self._server = start_web_server(grpc_port, web_port)
            proxy = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
            sinks.append(rr.GrpcSink(proxy))
            self.web_url = f"http://127.0.0.1:{web_port}/?url={quote(proxy, safe='')}"
        return sinks

    def close(self) -> None:
        """Flush and close every sink (the .rrd file is complete afterwards).

        A web-viewer server started by ``serve_web`` is stopped too.
        """
        if self._rec is not None:
            self._rec.flush()
            self._rec.disconnect()
            self._rec = None
        if self._server is not None:
            stop_web_server(self._server)
            self._server = None

    def __enter__(self) -> RerunSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def rec(self) -> rr.RecordingStream:
        """The recording stream (raises :class:`SinkUsageError` before :meth:`open`)."""
        if self._rec is None:
            raise SinkUsageError("RerunSink is not open: call open() first (or it was closed)")
        return self._rec

    # -- static scene ---------------------------------------------------------------------
    def _log_static_axes(self) -> None:
        rr, e = self._rr, self.layout.splane_extent_rad_s
        axes = [[[-1.25 * e, 0.0], [0.2 * e, 0.0]], [[0.0, -e], [0.0, e]]]
        self.rec.log(
            ENTITY_AXES,
            rr.LineStrips2D(axes, colors=[_AXIS_COLOR], radii=self._radius(1.5), draw_order=0.0),
            static=True,
        )
        ticks = np.arange(2.0, e + 1e-9, 2.0)
        tick_xy = np.vstack(
            [np.column_stack([-ticks, 0 * ticks]), np.column_stack([0 * ticks, -ticks])]
        )
        tick_labels = [f"{-t:g}" for t in ticks] + [f"{t:g}j" for t in ticks]
        self.rec.log(
            f"{ENTITY_AXES}/ticks",
            rr.Points2D(tick_xy, labels=tick_labels, radii=self._radius(3.0), colors=[_AXIS_COLOR]),
            static=True,
        )
        names = [*ROLES, "open loop", "target"]
        colors = [*(ROLE_COLORS[r] for r in ROLES), _OPEN_LOOP_COLOR, _TARGET_COLOR]
        legend_xy = [[-1.15 * e, -e * (0.9 - 0.12 * i)] for i in range(len(names))]
        self.rec.log(
            ENTITY_LEGEND,
            rr.Points2D(
                legend_xy, labels=names, colors=colors, radii=self._radius(7.0), show_labels=True
            ),
            static=True,
        )

    def log_open_loop(self, poles: ArrayLike) -> None:
        """Open-loop poles [rad/s] (from the model identified with zero gains, or known)."""
        rr = self._rr
        xy = splane_xy(poles)
        self.rec.log(
            ENTITY_OPEN_LOOP,
            rr.Points2D(
                xy,
                colors=[_OPEN_LOOP_COLOR],
                radii=self._radius(8.0),
                show_labels=True,
            ),
            static=True,
        )

    def log_targets(self, zeta: float, omega_n: float, threshold: float) -> None:
        """Target poles and the region of ζ and ωn within ±``threshold`` (fraction, 0.02 = 2 %)."""
        if not (0.0 < threshold < 1.0 and zeta > 0.0 and omega_n > 0.0):
            raise SinkUsageError(
                f"targets need zeta>0, omega_n>0, 0<threshold<1; got "
                f"{zeta!r}, {omega_n!r}, {threshold!r}"
            )
        rr = self._rr
        self._state.metric_targets = _metric_targets(zeta, omega_n, threshold)
        up, low = _second_order_poles(zeta, omega_n)
        self.rec.log(
            ENTITY_TARGET_POLES,
            rr.Points2D(
                splane_xy([up, low]),
                colors=[_TARGET_COLOR],
                radii=self._radius(5.0),
            ),
            static=True,
        )
        strips = _threshold_strips(zeta, omega_n, threshold)
        self.rec.log(
            ENTITY_THRESHOLD,
            rr.LineStrips2D(strips, colors=[(*_TARGET_COLOR, 160)], radii=self._radius(1.0)),
            static=True,
        )

    # -- per maneuver -----------------------------------------------------------------------
    def log_maneuver(
        self, index: int, role: str, record: ShortPeriodRecord, identification: IdentificationLike
    ) -> None:
        """One identified maneuver: poles, ±2σ contours, path, signals, θ, τ and γ.

        Parameters
        ----------
        index : maneuver number (1, 2, ...); the ``maneuver`` timeline.
        role : one of :data:`ROLES`.
        record : the measured signals, on vehicle time [s].
        identification : the estimates from ``core.identify.identify(record)``.
        """
        if role not in ROLE_COLORS:
            raise SinkUsageError(f"unknown maneuver role {role!r}; valid: {', '.join(ROLES)}")
        self._log_signals(index, role, record)
        self._set_time(float(record.t_s[-1]), index)
        poles = np.atleast_1d(np.asarray(identification.loes.poles, dtype=np.complex128))
        self._log_poles(index, role, poles, identification.metrics)
        if role != "perturbation":
            self._state.nominal_poles.append(poles)
            self._log_nominal_path()
        self._log_estimates(identification)
        self._log_metrics("estimate", identification.metrics, with_band=True)

    def _log_signals(self, index: int, role: str, record: ShortPeriodRecord) -> None:
        rr = self._rr
        times = rr.TimeColumn(TIMELINE_VEHICLE, duration=record.t_s)
        for name, attr, scale, _title in SIGNALS:
            path = signal_path(name, index)
            self.rec.log(
                path,
                rr.SeriesLines(colors=[ROLE_COLORS[role]], names=[f"#{index} {role}"]),
                static=True,
            )
            values = scale * np.asarray(getattr(record, attr), dtype=np.float64)
            self.rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))

    def _log_poles(self, index: int, role: str, poles: ComplexArray, metrics: _MetricsLike) -> None:
        rr = self._rr
        self.rec.log(
            maneuver_poles_path(role, index),
            rr.Points2D(
                splane_xy(poles),
                colors=[ROLE_COLORS[role]],
                radii=self._radius(6.0),
                labels=[str(index)] * poles.size,
                show_labels=True,
            ),
        )
        contours = self._pole_contours(metrics)
        if contours:
            self.rec.log(
                maneuver_sigma_path(role, index),
                rr.LineStrips2D(contours, colors=[ROLE_COLORS[role]], radii=self._radius(1.0)),
            )

    def _pole_contours(self, metrics: _MetricsLike) -> list[FloatArray]:
        """The ±2σ ellipse of γ from R, drawn around the upper and lower pole."""
        return _pole_contours(
            tuple(metrics.names),
            np.asarray(metrics.values, dtype=np.float64),
            np.asarray(metrics.cov, dtype=np.float64),
        )

    def _log_nominal_path(self) -> None:
        """Join the k-th pole (sorted by Im, descending) of successive nominal maneuvers."""
        sets = [p[np.argsort(-p.imag)] for p in self._state.nominal_poles]
        n = min(p.size for p in sets)
        strips = [splane_xy([p[k] for p in sets]) for k in range(n)]
        self.rec.log(
            ENTITY_NOMINAL_PATH,
            self._rr.LineStrips2D(strips, colors=[(200, 200, 200)], radii=self._radius(1.0)),
        )

    def _log_estimates(self, ident: IdentificationLike) -> None:
        loes = ident.loes
        rows = _band(loes.theta, loes.cov)
        for name, row in zip(loes.names, rows, strict=True):
            self._log_band(f"{ENTITY_THETA}/{_path_part(name)}", row)
        tau = _band([1e3 * ident.delay.tau_s], [1e3 * ident.delay.se_s])
        self._log_band(ENTITY_DELAY, tau[0])

    def _log_metrics(self, kind: str, metrics: _MetricsLike, *, with_band: bool) -> None:
        values = np.asarray(metrics.values, dtype=np.float64)
        rows = _band(values, metrics.cov)
        for i, name in enumerate(metrics.names):
            base = f"{ENTITY_METRICS}/{_path_part(name)}"
            if with_band:
                self._log_band(f"{base}/{kind}", rows[i])
            else:
                self.rec.log(f"{base}/{kind}", self._rr.Scalars([values[i]]))
            target = self._state.metric_targets.get(name)
            if target is not None:
                self._log_target(f"{base}/target", target)

    def _log_target(self, path: str, row: FloatArray) -> None:
        """Log [target] or [target, lower, upper threshold] as lines (styled once)."""
        if path not in self._state.styled:
            self._state.styled.add(path)
            names = ["target", "-threshold", "+threshold"][: row.size]
            colors = [_TARGET_COLOR, (*_TARGET_COLOR, 120), (*_TARGET_COLOR, 120)][: row.size]
            self.rec.log(path, self._rr.SeriesLines(names=names, colors=colors), static=True)
        self.rec.log(path, self._rr.Scalars(row))

    def _log_band(self, path: str, row: FloatArray) -> None:
        """Log [x, x-2σ, x+2σ] as three point series (styled once per entity)."""
        rr = self._rr
        if path not in self._state.styled:
            self._state.styled.add(path)
            self.rec.log(
                path,
                rr.SeriesPoints(
                    names=_BAND_NAMES,
                    markers=["circle", "up", "down"],
                    colors=[(31, 119, 180), (120, 120, 120), (120, 120, 120)],
                    marker_sizes=[4.0, 3.0, 3.0],
                ),
                static=True,
            )
        self.rec.log(path, rr.Scalars(row))

    # -- gains and live estimates -----------------------------------------------------------
    def log_gains(
        self,
        index: int,
        names: Sequence[str],
        values: ArrayLike,
        sigmas: ArrayLike | None = None,
        *,
        t_s: float | None = None,
    ) -> None:
        """Gains in force for maneuver ``index`` with their ±2σ (σ from cov(k) = M⁻¹).

        Parameters
        ----------
        index : maneuver number the gains are flown in.
        names, values : gain names and values (SI: k_alpha [rad/rad], k_q [s]).
        sigmas : standard deviations, same order; None logs the values alone.
        t_s : vehicle time [s] of the write; default: the last time logged.
        """
        x = np.atleast_1d(np.asarray(values, dtype=np.float64))
        if len(names) != x.size:
            raise SinkUsageError(f"{len(names)} gain names but {x.size} values")
        self._set_time(self._state.last_time_s if t_s is None else t_s, index)
        rows = _band(x, np.zeros_like(x) if sigmas is None else sigmas)
        for name, row in zip(names, rows, strict=True):
            path = f"{ENTITY_GAINS}/{_path_part(name)}"
            self._log_band(path, row if sigmas is not None else row[:1])

    def log_live_estimate(self, t_s: float, identification: IdentificationLike) -> None:
        """The running recursive estimate during a maneuver (about once a second).

        Parameters
        ----------
        t_s : vehicle time of the estimate [s].
        identification : estimate from the samples so far.
        """
        self.rec.set_time(TIMELINE_VEHICLE, duration=t_s)
        self._state.last_time_s = t_s
        poles = splane_xy(identification.loes.poles)
        self.rec.log(
            ENTITY_LIVE_POLES,
            self._rr.Points2D(
                poles, colors=[_LIVE_COLOR], radii=self._radius(4.0), labels=["live"] * len(poles)
            ),
        )
        self._log_metrics("live", identification.metrics, with_band=False)

    # -- small helpers ----------------------------------------------------------------------
    def _set_time(self, t_s: float, index: int) -> None:
        self.rec.set_time(TIMELINE_VEHICLE, duration=t_s)
        self.rec.set_time(TIMELINE_MANEUVER, sequence=index)
        self._state.last_time_s = t_s

    @staticmethod
    def _radius(points: float) -> float:
        """Radius in UI points (stored negative by rerun), the same size at any zoom."""
        return -abs(points)
