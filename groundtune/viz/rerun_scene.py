# rerun_scene.py - what every logging method of the Rerun sink shares, and the static scene
"""The base of :class:`~groundtune.viz.rerun_sink.RerunSink`: its state, the static s-plane scene
and the series helpers every logging method shares.

- :class:`SessionState`: what the sink remembers between calls (targets, nominal path, styled
  entities, last vehicle time).
- :class:`SinkBase`: the layout, the state, the static scene (axes, legend, open-loop poles,
  target poles and threshold region) and the helpers that log a value with its ±2σ band, a
  target line, the time and a radius in UI points.

The recording itself (:attr:`SinkBase.rec`) is the sink's: this module never imports ``rerun``
(the rerun module object is ``self._rr``, set by :meth:`RerunSink.open`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundtune.viz.rerun_entities import (
    AXIS_COLOR,
    BAND_NAMES,
    ENTITY_AXES,
    ENTITY_LEGEND,
    ENTITY_METRICS,
    ENTITY_OPEN_LOOP,
    ENTITY_TARGET_POLES,
    ENTITY_THRESHOLD,
    OPEN_LOOP_COLOR,
    ROLE_COLORS,
    ROLES,
    TARGET_COLOR,
    TIMELINE_MANEUVER,
    TIMELINE_VEHICLE,
    MetricsLike,
    SinkLayout,
    SinkUsageError,
    band,
    metric_targets,
    path_part,
    splane_xy,
    threshold_strips,
)
from groundtune.viz.splane import second_order_poles

__all__ = ["SessionState", "SinkBase"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass
class SessionState:
    """What the sink remembers between calls (targets, nominal path, last vehicle time)."""

    metric_targets: dict[str, FloatArray] = field(default_factory=dict)
    nominal_poles: list[ComplexArray] = field(default_factory=list)
    styled: set[str] = field(default_factory=set)
    last_time_s: float = 0.0


class SinkBase:
    """Layout, state, static scene and shared helpers of the sink (no recording of its own)."""

    def __init__(self, layout: SinkLayout | None = None) -> None:
        self.layout = layout if layout is not None else SinkLayout()
        self._rr: Any = None
        self._state = SessionState()

    @property
    def rec(self) -> Any:
        """The recording stream; :class:`~groundtune.viz.rerun_sink.RerunSink` provides it."""
        raise NotImplementedError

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

    # -- small helpers ----------------------------------------------------------------------
    def _set_time(self, t_s: float, index: int) -> None:
        self.rec.set_time(TIMELINE_VEHICLE, duration=t_s)
        self.rec.set_time(TIMELINE_MANEUVER, sequence=index)
        self._state.last_time_s = t_s

    @staticmethod
    def _radius(points: float) -> float:
        """Radius in UI points (stored negative by rerun), the same size at any zoom."""
        return -abs(points)
