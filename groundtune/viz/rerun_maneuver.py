# rerun_maneuver.py - per-maneuver logging of the Rerun sink
"""Per-maneuver logging of :class:`~groundtune.viz.rerun_sink.RerunSink`.

:class:`ManeuverLogger` logs one identified maneuver: its signals on the vehicle-time timeline,
its poles with the ±2σ contours on the s-plane, the path of the nominal (non-perturbation)
poles, the LOES parameters θ, the delay τ and the metrics γ with their ±2σ bands. No ``rerun``
import here (see :mod:`groundtune.viz.rerun_scene`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from groundtune.core.record import ShortPeriodRecord
from groundtune.viz.rerun_entities import (
    ENTITY_DELAY,
    ENTITY_NOMINAL_PATH,
    ENTITY_THETA,
    ROLE_COLORS,
    ROLES,
    SIGNALS,
    TIMELINE_VEHICLE,
    IdentificationLike,
    MetricsLike,
    SinkUsageError,
    band,
    maneuver_poles_path,
    maneuver_sigma_path,
    path_part,
    pole_contours,
    signal_path,
    splane_xy,
)
from groundtune.viz.rerun_scene import SinkBase

__all__ = ["ManeuverLogger"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


class ManeuverLogger(SinkBase):
    """The sink's ``log_maneuver``: one identified maneuver, all it shows."""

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
