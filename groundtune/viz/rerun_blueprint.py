"""The Rerun viewer layout (blueprint) of a tuning session, declared once.

s-plane and metrics on the left; time series, estimates and gains on the right; one view per
LOES parameter, metric and gain of the :class:`~groundtune.viz.rerun_entities.SinkLayout`.
rerun is imported lazily, inside the functions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from groundtune.viz.rerun_entities import (
    ENTITY_DELAY,
    ENTITY_GAINS,
    ENTITY_METRICS,
    ENTITY_SIGNALS,
    ENTITY_SPLANE,
    ENTITY_THETA,
    SIGNALS,
    TIMELINE_VEHICLE,
    SinkLayout,
    path_part,
    splane_xy,
)
from groundtune.viz.splane import second_order_poles

if TYPE_CHECKING:
    import rerun.blueprint as rrb

__all__ = ["session_blueprint"]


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
        _history_view(f"{ENTITY_THETA}/{path_part(n)}", f"{n} ±2σ") for n in layout.theta_names
    ]
    thetas.append(_history_view(ENTITY_DELAY, "τ [ms] ±2σ"))
    metrics = [
        _history_view(f"{ENTITY_METRICS}/{path_part(n)}", f"{n} ±2σ vs target")
        for n in layout.metric_names
    ]
    gains = [
        _history_view(f"{ENTITY_GAINS}/{path_part(n)}", f"{n} ±2σ") for n in layout.gain_names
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
        splane_xy(second_order_poles(zeta, omega_n)[0])[0],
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


