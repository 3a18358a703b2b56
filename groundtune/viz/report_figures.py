"""The report's figures (Grauer's Figs. 4-8) as matplotlib figures, from :class:`ReportData`.

matplotlib is imported lazily, inside the figure functions, and only through
``matplotlib.figure.Figure`` (no pyplot, no window, Agg rendering on save).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import DataError
from groundtune.viz.report_data import ManeuverPoint, ReportData, WindowSpan, target_of
from groundtune.viz.splane import (
    N_SIGMA,
    ROLE_COLORS,
    ROLES,
    second_order_poles,
    sigma_ellipse,
    threshold_outline,
    zeta_wn_index,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["Series", "DPI", "figure_time_histories", "figure_splane", "figure_theta",
           "figure_metrics", "figure_gains"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
#: Recorded signal: (vehicle time [s], values in SI), keyed by profile signal name.
Series = Mapping[str, tuple[FloatArray, FloatArray]]

DPI = 110
_OPEN_LOOP = "#7f7f7f"
_TARGET = "#d62728"
_FAILED = "#c7c7c7"
_RAD2DEG = float(np.degrees(1.0))
# (signal name, scale to display unit, axis label) for Fig. 4
_SIGNALS: tuple[tuple[str, float, str], ...] = (
    ("alpha_rad", _RAD2DEG, "α [deg]"),
    ("q_rad_s", _RAD2DEG, "q [deg/s]"),
    ("az_g", 1.0, "a_z [g]"),
    ("eta_rad", _RAD2DEG, "stick η [deg]"),
    ("delta_rad", _RAD2DEG, "elevator δ [deg]"),
)
_THETA_LABELS: dict[str, str] = {
    "L_alpha": "L_α [1/s]", "L_q": "L_q [-]", "L_eta": "L_η [1/s]",
    "M_alpha": "M_α [1/s²]", "M_q": "M_q [1/s]", "M_eta": "M_η [1/s²]",
}
_METRIC_LABELS: dict[str, str] = {
    "zeta": "ζ [-]", "omega_n_rad_s": "ωn [rad/s]", "omega_n": "ωn [rad/s]",
    "pole_real_rad_s": "Re s [rad/s]", "pole_imag_rad_s": "Im s [rad/s]",
    "settling_time_s": "settling time [s]", "overshoot": "overshoot [-]",
}


# --- figure helpers --------------------------------------------------------------------------
def _new_figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")


def _color(role: str) -> tuple[float, float, float]:
    r, g, b = ROLE_COLORS.get(role, (0, 0, 0))
    return (r / 255.0, g / 255.0, b / 255.0)


def _role_legend(ax: Axes, roles: Sequence[str], also: Sequence[Any] = (),
                 **extra: str) -> None:
    """Legend: one entry per role present, ``extra`` label -> colour dashed lines, ``also``."""
    from matplotlib.lines import Line2D

    order = [r for r in ROLES if r in roles] + sorted(set(roles) - set(ROLES))
    handles = [Line2D([], [], color=_color(r), marker="o", ls="", label=r) for r in order]
    handles += [Line2D([], [], color=c, ls="--", label=lab) for lab, c in extra.items()]
    ax.legend(handles=[*handles, *also], fontsize=8, loc="best")


def _errorbars(ax: Axes, data: ReportData, values: FloatArray, sigmas: FloatArray) -> None:
    """Per maneuver: the value and a ±2σ bar, coloured by role."""
    for point, v, s in zip(data.maneuvers, values, sigmas, strict=True):
        err = None if not np.isfinite(s) else N_SIGMA * s
        ax.errorbar(point.number, v, yerr=err, fmt="o", color=_color(point.role), capsize=3,
                    ms=5)
    ax.set_xticks([p.number for p in data.maneuvers])
    ax.grid(True, alpha=0.3)


def _upper_poles(zeta: FloatArray, omega_n: FloatArray) -> ComplexArray:
    return second_order_poles(zeta, omega_n)[0]


def _region(zeta: float, omega_n: float, thr_z: float, thr_w: float, n: int = 40
            ) -> ComplexArray:
    """Closed outline (upper half) of ζ within ±thr_z and ωn within ±thr_w of the target."""
    return _upper_poles(*threshold_outline(zeta, omega_n, thr_z, thr_w, n))


def _sigma_contour(point: ManeuverPoint, idx: tuple[int, int], n: int = 60) -> ComplexArray:
    """The ±2σ ellipse of (ζ, ωn) from R, mapped to the upper s-plane."""
    iz, iw = idx
    ring = sigma_ellipse(point.metrics[[iz, iw]],
                         point.metric_cov[np.ix_([iz, iw], [iz, iw])], n)
    return _upper_poles(ring[:, 0], np.clip(ring[:, 1], 0.0, None))


# --- Fig. 4 ----------------------------------------------------------------------------------
def figure_time_histories(data: ReportData, series: Series) -> Figure:
    """Fig. 4: the five signals of every window on vehicle time, coloured by role.

    Parameters
    ----------
    data : the report data (its windows).
    series : recorded signals, (t [s], value [SI]) per name (``alpha_rad``, ``q_rad_s``, ``az_g``,
        ``eta_rad``, ``delta_rad``).

    Raises
    ------
    DataError
        If a signal is missing from ``series`` or no window has samples.
    """
    missing = [name for name, _, _ in _SIGNALS if name not in series]
    if missing:
        raise DataError(f"time histories need signals {missing}; got {sorted(series)}")
    fig = _new_figure(11.0, 8.5)
    axes = fig.subplots(len(_SIGNALS), 1, sharex=True)
    plotted = 0
    for win in data.windows:
        plotted += _plot_window(axes, win, series)
    if plotted == 0:
        raise DataError("no recorded samples inside any maneuver window")
    for ax, (_, _, label) in zip(axes, _SIGNALS, strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for win in data.windows:
        axes[0].annotate(f"{win.number}", ((win.t0_s + win.t1_s) / 2, 1.0),
                         xycoords=("data", "axes fraction"), ha="center", va="bottom",
                         fontsize=8, color=_color(win.role) if win.accepted else _FAILED)
    axes[-1].set_xlabel("vehicle time [s]")
    _role_legend(axes[0], [w.role for w in data.windows if w.accepted],
                 **({"not used": _FAILED} if any(not w.accepted for w in data.windows) else {}))
    fig.suptitle(f"{data.title}: maneuver time histories")
    return fig


def _plot_window(axes: Sequence[Axes], win: WindowSpan, series: Series) -> int:
    color = _color(win.role) if win.accepted else _FAILED
    count = 0
    for ax, (name, scale, _) in zip(axes, _SIGNALS, strict=True):
        t, v = series[name]
        keep = (t >= win.t0_s) & (t <= win.t1_s)
        if np.any(keep):
            ax.plot(t[keep], scale * v[keep], color=color, lw=0.8)
            count += int(np.count_nonzero(keep))
        ax.axvspan(win.t0_s, win.t1_s, color=color, alpha=0.06, lw=0)
    return count


# --- Fig. 5 ----------------------------------------------------------------------------------
def figure_splane(data: ReportData) -> Figure:
    """Fig. 5: the s-plane pole migration, whole view (left) and near the target (right)."""
    fig = _new_figure(12.0, 5.5)
    whole, zoom = fig.subplots(1, 2)
    for ax in (whole, zoom):
        _draw_target(ax, data)
        _draw_maneuver_poles(ax, data, label=ax is zoom)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.axvline(0.0, color="k", lw=0.5)
        ax.set_xlabel("Re s [rad/s]")
        ax.set_ylabel("Im s [rad/s]")
        ax.grid(True, alpha=0.3)
    if data.open_loop_poles is not None:
        ol = data.open_loop_poles
        whole.plot(ol.real, ol.imag, "x", color=_OPEN_LOOP, ms=9, mew=2,
                   label="open loop (feedback removed)")
    _zoom_limits(zoom, data)
    whole.set_title("closed-loop poles per maneuver")
    zoom.set_title("near the target (upper half)")
    labelled, _ = whole.get_legend_handles_labels()
    _role_legend(whole, [p.role for p in data.maneuvers], labelled, **{"nominal path": "k"})
    tgt = target_of(data)
    region = "" if tgt is None else (f" (target region: ζ within ±{100 * tgt[2]:g} %, "
                                     f"ωn within ±{100 * tgt[3]:g} %)")
    fig.suptitle(f"{data.title}: pole migration{region}")
    return fig


def _draw_target(ax: Axes, data: ReportData) -> None:
    tgt = target_of(data)
    if tgt is None:
        return
    zeta, omega, thr_z, thr_w = tgt
    outline = _region(zeta, omega, thr_z, thr_w)
    for sign in (1.0, -1.0):
        ax.fill(outline.real, sign * outline.imag, color=_TARGET, alpha=0.25, lw=0.8,
                label="threshold region" if sign > 0 else None)
    pole = complex(_upper_poles(np.array([zeta]), np.array([omega]))[0])
    ax.plot([pole.real] * 2, [pole.imag, -pole.imag], "+", color=_TARGET, ms=12, mew=2,
            label=f"target ζ={zeta:g}, ωn={omega:g}")


def _draw_maneuver_poles(ax: Axes, data: ReportData, *, label: bool) -> None:
    idx = zeta_wn_index(data.metric_names)
    nominal = [p for p in data.maneuvers if p.role != "perturbation" and p.poles.size]
    for sign in (1.0, -1.0):
        path = [_upper(p.poles) for p in nominal]
        ax.plot([s.real for s in path], [sign * s.imag for s in path], "--", color="k", lw=0.8)
    for p in data.maneuvers:
        if not p.poles.size:
            continue
        c = _color(p.role)
        ax.plot(p.poles.real, p.poles.imag, "o", color=c, ms=5)
        if idx is not None and np.all(np.isfinite(p.metric_cov)):
            ring = _sigma_contour(p, idx)
            for sign in (1.0, -1.0):
                ax.plot(ring.real, sign * ring.imag, color=c, lw=0.6, alpha=0.7)
        if label:
            up = _upper(p.poles)
            ax.annotate(str(p.number), (up.real, up.imag), textcoords="offset points",
                        xytext=(4, 4), fontsize=8, color=c)


def _upper(poles: ComplexArray) -> complex:
    return complex(poles[int(np.argmax(poles.imag))])


def _zoom_limits(ax: Axes, data: ReportData) -> None:
    pts = [_upper(p.poles) for p in data.maneuvers if p.poles.size]
    idx = zeta_wn_index(data.metric_names)
    if idx is not None:
        pts += [z for p in data.maneuvers if np.all(np.isfinite(p.metric_cov))
                for z in _sigma_contour(p, idx)]
    tgt = target_of(data)
    if tgt is not None:
        pts += list(_region(*tgt))
    if not pts:
        return
    re = np.array([p.real for p in pts])
    im = np.array([p.imag for p in pts])
    pad_re = 0.05 * max(float(np.ptp(re)), 0.5)
    pad_im = 0.05 * max(float(np.ptp(im)), 0.5)
    ax.set_xlim(float(re.min()) - pad_re, float(re.max()) + pad_re)
    ax.set_ylim(max(float(im.min()) - pad_im, 0.0), float(im.max()) + pad_im)


# --- Figs. 6-8 ---------------------------------------------------------------------------------
def _fit(x: FloatArray, n: int) -> FloatArray:
    """``x`` as length ``n``: itself, or NaN when it has another length (θ not journaled)."""
    return x if x.size == n else np.full(n, np.nan)


def figure_theta(data: ReportData) -> Figure:
    """Fig. 6: each LOES parameter and the delay τ, ±2σ, per maneuver."""
    names = data.theta_names
    n = len(names) + 1
    cols = 4 if n > 6 else 3
    rows = -(-n // cols)
    fig = _new_figure(3.2 * cols, 2.6 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True)).ravel()
    thetas = np.array([_fit(p.theta, len(names)) for p in data.maneuvers])
    sigmas = np.array([_fit(p.theta_sigmas, len(names)) for p in data.maneuvers])
    for k, name in enumerate(names):
        _errorbars(axes[k], data, thetas[:, k], sigmas[:, k])
        axes[k].set_ylabel(_THETA_LABELS.get(name, name))
    tau = np.array([p.tau_s for p in data.maneuvers]) * 1e3
    tau_se = np.array([p.tau_se_s for p in data.maneuvers]) * 1e3
    _errorbars(axes[len(names)], data, tau, tau_se)
    axes[len(names)].set_ylabel("τ [ms]")
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(0, n - cols):n]:
        ax.set_xlabel("maneuver")
        ax.xaxis.set_tick_params(labelbottom=True)
    _role_legend(axes[0], [p.role for p in data.maneuvers])
    fig.suptitle(f"{data.title}: LOES estimates ±2σ")
    return fig


def _column(n: int) -> tuple[Figure, Any]:
    """A figure of ``n`` stacked axes sharing the maneuver axis."""
    fig = _new_figure(6.0, 2.8 * n)
    return fig, np.atleast_1d(fig.subplots(n, 1, sharex=True))


def figure_metrics(data: ReportData) -> Figure:
    """Fig. 7: γ ±2σ per maneuver, the target (dashed) and the threshold band (shaded)."""
    fig, axes = _column(len(data.metric_names))
    values = np.array([p.metrics for p in data.maneuvers])
    sigmas = np.array([p.metric_sigmas for p in data.maneuvers])
    for k, name in enumerate(data.metric_names):
        ax, target, thr = axes[k], data.targets[k], data.thresholds[k]
        ax.axhspan(target * (1 - thr), target * (1 + thr), color=_TARGET, alpha=0.2, lw=0)
        ax.axhline(target, color=_TARGET, ls="--", lw=1)
        _errorbars(ax, data, values[:, k], sigmas[:, k])
        ax.set_ylabel(_METRIC_LABELS.get(name, name))
    axes[-1].set_xlabel("maneuver")
    _role_legend(axes[0], [p.role for p in data.maneuvers], target=_TARGET)
    fig.suptitle(f"{data.title}: metrics ±2σ (band: target ± threshold)")
    return fig


def figure_gains(data: ReportData) -> Figure:
    """Fig. 8: gains flown per maneuver, ±2σ from cov(k) = M⁻¹ where an update has one."""
    fig, axes = _column(len(data.gain_names))
    gains = np.array([p.gains for p in data.maneuvers])
    sigmas = np.array([p.gain_sigmas for p in data.maneuvers])
    for k, name in enumerate(data.gain_names):
        ax = axes[k]
        if data.final_gains is not None:
            g = data.final_gains[k]
            s = data.final_gain_sigmas[k] if data.final_gain_sigmas is not None else np.nan
            ax.axhline(g, color="k", ls="--", lw=1)
            if np.isfinite(s):
                ax.axhspan(g - N_SIGMA * s, g + N_SIGMA * s, color="k", alpha=0.1, lw=0)
        _errorbars(ax, data, gains[:, k], sigmas[:, k])
        ax.set_ylabel(name)
    axes[-1].set_xlabel("maneuver")
    extra = {"final ±2σ": "k"} if data.final_gains is not None else {}
    _role_legend(axes[0], [p.role for p in data.maneuvers], **extra)
    fig.suptitle(f"{data.title}: gains per maneuver ±2σ")
    return fig
