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
(pure, no rerun). The sink is put together from four modules, none but this one importing rerun:

- :mod:`groundtune.viz.rerun_scene`     its state, the static scene (axes, legend, open-loop
  and target poles, threshold region) and the helpers every logging method shares;
- :mod:`groundtune.viz.rerun_maneuver`  per-maneuver logging (``log_maneuver``);
- :mod:`groundtune.viz.rerun_live`      gains and the live estimate (``log_gains``,
  ``log_live_estimate``);
- this module                           the recording: its sinks (file, native viewer, web
  viewer), ``open``/``close`` and the ``rec`` stream, and the public names re-exported.

Headless use: nothing opens a window unless ``spawn_viewer=True``; set ``RERUN_ANALYTICS=0``
(done here with ``os.environ.setdefault`` before rerun is imported).
"""

from __future__ import annotations

import os
import subprocess
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

from groundtune.viz.rerun_blueprint import session_blueprint
from groundtune.viz.rerun_entities import (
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
    ROLE_COLORS,
    ROLES,
    SIGNALS,
    TIMELINE_MANEUVER,
    TIMELINE_VEHICLE,
    IdentificationLike,
    SinkLayout,
    SinkUsageError,
    maneuver_poles_path,
    maneuver_sigma_path,
    signal_path,
    splane_xy,
)
from groundtune.viz.rerun_live import LiveLogger
from groundtune.viz.rerun_maneuver import ManeuverLogger
from groundtune.viz.rerun_scene import SessionState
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


class RerunSink(ManeuverLogger, LiveLogger):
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
        super().__init__(layout)
        self._rec: rr.RecordingStream | None = None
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
        self._rr, self._state = rr, SessionState()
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
