# rerun_sink.py - the Rerun live view of a tuning session
"""Rerun live view of a tuning session: pole migration on the s-plane, signals and estimates.

This module and :mod:`groundtune.viz.rerun_blueprint` (the viewer layout) are the only ones of
groundtune that import ``rerun``, and they do so lazily, inside :meth:`RerunSink.open` and
:func:`session_blueprint`, so importing groundtune never loads the viewer bindings. The tuning app
calls one method per event (open loop known, targets set, maneuver identified, gains written,
live estimate updated); every method logs to one explicit ``RecordingStream``.

Entity paths are the constants of :mod:`groundtune.viz.rerun_entities` (``ENTITY_*`` and the
``*_path`` helpers); the blueprint is declared once, by
:func:`~groundtune.viz.rerun_blueprint.session_blueprint`. Two timelines are set:
``vehicle_time`` (duration since boot [s]; the default in the viewer) and ``maneuver``
(sequence, the maneuver number).

What is logged where, and the s-plane geometry, are :mod:`groundtune.viz.rerun_entities`
(pure, no rerun); this module is the blueprint and the sink.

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
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundtune.core.record import ShortPeriodRecord
from groundtune.viz.rerun_blueprint import session_blueprint
from groundtune.viz.rerun_entities import (
    AXIS_COLOR,
    BAND_NAMES,
    ENTITY_AXES,
    ENTITY_DELAY,
    ENTITY_GAINS,
    ENTITY_LEGEND,
    ENTITY_LIVE_POLES,
    ENTITY_METRICS,
    ENTITY_NOMINAL_PATH,
    ENTITY_OPEN_LOOP,
    ENTITY_SIGNALS,
    ENTITY_SPLANE,
    ENTITY_TARGET_POLES,
    ENTITY_THETA,
    ENTITY_THRESHOLD,
    LIVE_COLOR,
    OPEN_LOOP_COLOR,
    ROLE_COLORS,
    ROLES,
    SIGNALS,
    TARGET_COLOR,
    TIMELINE_MANEUVER,
    TIMELINE_VEHICLE,
    IdentificationLike,
    MetricsLike,
    SinkLayout,
    SinkUsageError,
    band,
    maneuver_poles_path,
    maneuver_sigma_path,
    metric_targets,
    path_part,
    pole_contours,
    signal_path,
    splane_xy,
    threshold_strips,
)
from groundtune.viz.splane import second_order_poles
from groundtune.viz.web_viewer import rerun_executable, start_web_server, stop_web_server

if TYPE_CHECKING:
    import rerun as rr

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
            rr.LineStrips2D(axes, colors=[AXIS_COLOR], radii=self._radius(1.5), draw_order=0.0),
            static=True,
        )
        ticks = np.arange(2.0, e + 1e-9, 2.0)
        tick_xy = np.vstack(
            [np.column_stack([-ticks, 0 * ticks]), np.column_stack([0 * ticks, -ticks])]
        )
        tick_labels = [f"{-t:g}" for t in ticks] + [f"{t:g}j" for t in ticks]
        self.rec.log(
            f"{ENTITY_AXES}/ticks",
            rr.Points2D(tick_xy, labels=tick_labels, radii=self._radius(3.0), colors=[AXIS_COLOR]),
            static=True,
        )
        names = [*ROLES, "open loop", "target"]
        colors = [*(ROLE_COLORS[r] for r in ROLES), OPEN_LOOP_COLOR, TARGET_COLOR]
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
                colors=[OPEN_LOOP_COLOR],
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
        self._state.metric_targets = metric_targets(zeta, omega_n, threshold)
        up, low = second_order_poles(zeta, omega_n)
        self.rec.log(
            ENTITY_TARGET_POLES,
            rr.Points2D(
                splane_xy([up, low]),
                colors=[TARGET_COLOR],
                radii=self._radius(5.0),
            ),
            static=True,
        )
        strips = threshold_strips(zeta, omega_n, threshold)
        self.rec.log(
            ENTITY_THRESHOLD,
            rr.LineStrips2D(strips, colors=[(*TARGET_COLOR, 160)], radii=self._radius(1.0)),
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

    def _log_poles(self, index: int, role: str, poles: ComplexArray, metrics: MetricsLike) -> None:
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

    def _pole_contours(self, metrics: MetricsLike) -> list[FloatArray]:
        """The ±2σ ellipse of γ from R, drawn around the upper and lower pole."""
        return pole_contours(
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
        rows = band(loes.theta, loes.cov)
        for name, row in zip(loes.names, rows, strict=True):
            self._log_band(f"{ENTITY_THETA}/{path_part(name)}", row)
        tau = band([1e3 * ident.delay.tau_s], [1e3 * ident.delay.se_s])
        self._log_band(ENTITY_DELAY, tau[0])

    def _log_metrics(self, kind: str, metrics: MetricsLike, *, with_band: bool) -> None:
        values = np.asarray(metrics.values, dtype=np.float64)
        rows = band(values, metrics.cov)
        for i, name in enumerate(metrics.names):
            base = f"{ENTITY_METRICS}/{path_part(name)}"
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
            colors = [TARGET_COLOR, (*TARGET_COLOR, 120), (*TARGET_COLOR, 120)][: row.size]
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
                    names=BAND_NAMES,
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
        rows = band(x, np.zeros_like(x) if sigmas is None else sigmas)
        for name, row in zip(names, rows, strict=True):
            path = f"{ENTITY_GAINS}/{path_part(name)}"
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
                poles, colors=[LIVE_COLOR], radii=self._radius(4.0), labels=["live"] * len(poles)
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
