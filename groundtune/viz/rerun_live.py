# rerun_live.py - gains and live estimates of the Rerun sink
"""Gains and live estimates of :class:`~groundtune.viz.rerun_sink.RerunSink`.

:class:`LiveLogger` logs the gains in force for a maneuver with their ±2σ, and the running
recursive estimate during a maneuver (the live poles on the s-plane and the live metrics). No
``rerun`` import here (see :mod:`groundtune.viz.rerun_scene`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from groundtune.viz.rerun_entities import (
    ENTITY_GAINS,
    ENTITY_LIVE_POLES,
    LIVE_COLOR,
    TIMELINE_VEHICLE,
    IdentificationLike,
    SinkUsageError,
    band,
    path_part,
    splane_xy,
)
from groundtune.viz.rerun_scene import SinkBase

__all__ = ["LiveLogger"]


class LiveLogger(SinkBase):
    """The sink's ``log_gains`` and ``log_live_estimate``."""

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
