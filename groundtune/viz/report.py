"""Static report of a tuning session: the paper's Figures 4-8 as PNG and one HTML page.

The data come from a session journal (:func:`groundtune.session.journal.read_journal`): the plans
the
strategy decided, the estimates fed back (``EstimateReady`` observations: θ with covariance, γ with
covariance R, the identified closed-loop model), the stop decision and the outcome.
:func:`report_data` collects them into a frozen :class:`ReportData`; the ``figure_*`` functions
turn that into matplotlib figures; :func:`write_report` saves the PNGs and the HTML page.

Figures (numbered as in Grauer's Learn-to-Fly paper):

- Fig. 4 ``fig4_time_histories.png``: α, q, a_z, stick η and elevator δ of every maneuver window
  on vehicle time (needs the recorded signals, e.g. from the session's tlog);
- Fig. 5 ``fig5_splane.png``: s-plane pole migration: open-loop poles, closed-loop poles of every
  maneuver coloured by role and numbered, the path of the nominal (baseline/update) poles, ±2σ
  contours from R, the target poles and the threshold region (ζ and ωn within ±threshold);
- Fig. 6 ``fig6_theta.png``: LOES parameters θ and the delay τ, ±2σ, per maneuver;
- Fig. 7 ``fig7_metrics.png``: metrics γ ±2σ per maneuver against the targets and thresholds;
- Fig. 8 ``fig8_gains.png``: gains flown per maneuver, ±2σ where the update has cov(k) = M⁻¹.

matplotlib is imported lazily, inside the figure functions, and only through
``matplotlib.figure.Figure`` (no pyplot, no window, Agg rendering on save).
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from groundtune.core.placement import open_loop_model
from groundtune.core.tuner import ManeuverPlan, Observation, Stop
from groundtune.errors import DataError, GroundtuneError
from groundtune.protocol import session as ses
from groundtune.protocol.session import SessionConfig
from groundtune.session.journal import Journal, config_from_header, rebuild_session
from groundtune.session.summary import format_summary, summarize, summary_json
from groundtune.viz.rerun_sink import ROLE_COLORS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "ManeuverPoint",
    "WindowSpan",
    "ReportData",
    "ReportFiles",
    "Series",
    "FIGURE_FILES",
    "report_data",
    "target_of",
    "figure_time_histories",
    "figure_splane",
    "figure_theta",
    "figure_metrics",
    "figure_gains",
    "render_png",
    "html_page",
    "write_report",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
#: Recorded signal: (vehicle time [s], values in SI), keyed by profile signal name.
Series = Mapping[str, tuple[FloatArray, FloatArray]]

#: Figure key -> PNG file name.
FIGURE_FILES: dict[str, str] = {
    "fig4": "fig4_time_histories.png",
    "fig5": "fig5_splane.png",
    "fig6": "fig6_theta.png",
    "fig7": "fig7_metrics.png",
    "fig8": "fig8_gains.png",
}
_CAPTIONS: dict[str, str] = {
    "fig4": "Fig. 4 - maneuver time histories (vehicle time)",
    "fig5": "Fig. 5 - s-plane pole migration",
    "fig6": "Fig. 6 - LOES parameter estimates θ and delay τ, ±2σ",
    "fig7": "Fig. 7 - metrics γ ±2σ against the targets",
    "fig8": "Fig. 8 - gains per maneuver, ±2σ",
}
_N_SIGMA = 2.0
_DPI = 110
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
_ZETA_NAMES = ("zeta",)
_OMEGA_NAMES = ("omega_n_rad_s", "omega_n")


# --- data ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ManeuverPoint:
    """One maneuver whose estimate the strategy accepted.

    Attributes
    ----------
    number : maneuver number (1, 2, ...).
    role : "baseline", "perturbation" or "update".
    gains : gains flown, in :attr:`ReportData.gain_names` order.
    gain_sigmas : 1σ of the gains from the update's cov(k) (NaN when none).
    metrics, metric_cov : γ and its covariance R.
    theta, theta_cov : LOES parameters and covariance (NaN when not journaled).
    tau_s, tau_se_s : equivalent delay and its standard error [s] (NaN when unknown).
    poles : closed-loop poles of the identified model [rad/s] (empty when no model).
    """

    number: int
    role: str
    gains: tuple[float, ...]
    gain_sigmas: tuple[float, ...]
    metrics: FloatArray
    metric_cov: FloatArray
    theta: FloatArray
    theta_cov: FloatArray
    tau_s: float
    tau_se_s: float
    poles: ComplexArray

    @property
    def metric_sigmas(self) -> FloatArray:
        """1σ of γ [units of γ]."""
        return _sigmas(self.metric_cov)

    @property
    def theta_sigmas(self) -> FloatArray:
        """1σ of θ."""
        return _sigmas(self.theta_cov)


@dataclass(frozen=True)
class WindowSpan:
    """One window flown: maneuver number, role, vehicle-time span [s], accepted, why not."""

    number: int
    role: str
    t0_s: float
    t1_s: float
    accepted: bool
    reason: str = ""


@dataclass(frozen=True)
class ReportData:
    """Everything the figures and the page show, read from one journal.

    Attributes
    ----------
    title : scenario name.
    source : the journal it came from.
    gain_names, metric_names, theta_names : names in order.
    targets, thresholds : γ targets and relative thresholds (0.02 = ±2 %).
    maneuvers : the accepted maneuvers in order.
    windows : every window flown, accepted or not.
    open_loop_poles : poles of the identified model with the feedback removed [rad/s] (None).
    final_gains, final_gain_sigmas : the stop decision's gains and 1σ (None when no stop).
    final_metrics, final_metric_sigmas : the stop decision's γ and 1σ (else the last maneuver's).
    summary_text, summary : the final summary (text and JSON-able) when the session finished.
    status : one line: how the session ended, or where the journal stops.
    """

    title: str
    source: str
    gain_names: tuple[str, ...]
    metric_names: tuple[str, ...]
    theta_names: tuple[str, ...]
    targets: tuple[float, ...]
    thresholds: tuple[float, ...]
    maneuvers: tuple[ManeuverPoint, ...]
    windows: tuple[WindowSpan, ...]
    open_loop_poles: ComplexArray | None
    final_gains: tuple[float, ...] | None
    final_gain_sigmas: tuple[float, ...] | None
    final_metrics: tuple[float, ...]
    final_metric_sigmas: tuple[float, ...]
    summary_text: str | None
    summary: dict[str, Any] | None
    status: str


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote: figure key -> PNG path, the HTML page, skip notes."""

    figures: dict[str, Path]
    html: Path
    notes: tuple[str, ...]


def _sigmas(cov: FloatArray) -> FloatArray:
    c = np.asarray(cov, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        return np.full(c.shape[0] if c.ndim else 0, np.nan)
    return np.sqrt(np.clip(np.diag(c), 0.0, None))


def _cov_sigmas(cov: Any, n: int) -> tuple[float, ...]:
    if cov is None:
        return (float("nan"),) * n
    c = np.asarray(cov, dtype=np.float64)
    if c.shape != (n, n):
        return (float("nan"),) * n
    return tuple(float(s) for s in np.sqrt(np.clip(np.diag(c), 0.0, None)))


@dataclass
class _Scan:
    """Mutable accumulator while walking the journal (private)."""

    plans: dict[int, ManeuverPlan]
    observations: dict[int, Observation]
    windows: list[list[Any]]
    stop: Stop | None = None
    outcome: ses.Outcome | None = None
    last_state: str = "idle"


def _scan(journal: Journal) -> _Scan:
    scan = _Scan({}, {}, [])
    for entry in journal.entries:
        ev, cmds = entry.event, entry.commands
        rejected = {c.maneuver: c.reasons for c in cmds if isinstance(c, ses.Rejected)}
        if isinstance(ev, ses.ManeuverWindowReady):
            scan.windows.append([ev.maneuver, ev.start_s, ev.end_s, False, "no estimate"])
        elif isinstance(ev, ses.EstimateReady) and scan.windows:
            reasons = rejected.get(ev.maneuver)
            if reasons is None:
                scan.observations[ev.maneuver] = ev.observation
            scan.windows[-1][3:] = [reasons is None, "; ".join(reasons or ())]
        elif isinstance(ev, ses.EstimateFailed) and scan.windows:
            scan.windows[-1][3:] = [False, ev.reason]
        for c in cmds:
            if isinstance(c, ses.Decided) and isinstance(c.decision, ManeuverPlan):
                scan.plans[c.decision.index] = c.decision
            elif isinstance(c, ses.Decided) and isinstance(c.decision, Stop):
                scan.stop = c.decision
            elif isinstance(c, ses.Finish):
                scan.outcome = c.outcome
        scan.last_state = entry.state
    return scan


def _theta_of(obs: Observation, note: Mapping[str, Any] | None) -> tuple[FloatArray, FloatArray]:
    """θ and cov(θ) from the observation, else from the driver's identification note."""
    theta, cov = obs.theta, obs.theta_cov
    if theta is None and note is not None:
        theta, cov = note.get("theta"), note.get("theta_cov")
    t = np.asarray(theta if theta is not None else [], dtype=np.float64).ravel()
    c = np.asarray(cov, dtype=np.float64) if cov is not None else np.full((t.size,) * 2, np.nan)
    if c.shape != (t.size, t.size):
        c = np.full((t.size, t.size), np.nan)
    return t, c


def _point(index: int, plan: ManeuverPlan, obs: Observation,
           note: Mapping[str, Any] | None) -> ManeuverPoint:
    n = len(plan.gains)
    cov = plan.proposal.gain_cov if plan.proposal is not None else None
    theta, theta_cov = _theta_of(obs, note)
    poles = (np.linalg.eigvals(obs.model.a_matrix).astype(np.complex128)
             if obs.model is not None else np.zeros(0, dtype=np.complex128))
    return ManeuverPoint(
        number=index + 1, role=plan.role, gains=tuple(map(float, plan.gains)),
        gain_sigmas=_cov_sigmas(cov, n),
        metrics=np.asarray(obs.metrics.values, dtype=np.float64),
        metric_cov=np.asarray(obs.metrics.cov, dtype=np.float64), theta=theta,
        theta_cov=theta_cov, tau_s=float("nan") if obs.tau_s is None else float(obs.tau_s),
        tau_se_s=float("nan") if obs.tau_se_s is None else float(obs.tau_se_s), poles=poles)


def _identification_notes(journal: Journal) -> dict[int, Mapping[str, Any]]:
    """The driver's ``identification`` notes by maneuver index (the last one of each)."""
    out: dict[int, Mapping[str, Any]] = {}
    for note in journal.notes:
        data = note.get("data")
        if note.get("what") == "identification" and isinstance(data, dict):
            if isinstance(data.get("maneuver"), int):
                out[data["maneuver"]] = data
    return out


def _theta_names(journal: Journal, n: int) -> tuple[str, ...]:
    """θ names from the driver's ``identification`` notes, else ``theta_0``, ..."""
    for note in journal.notes:
        data = note.get("data")
        names = data.get("theta_names") if isinstance(data, dict) else None
        if note.get("what") == "identification" and names and len(names) == n:
            return tuple(str(x) for x in names)
    return tuple(f"theta_{i}" for i in range(n))


def _summary(journal: Journal, config: SessionConfig) -> tuple[str | None, dict[str, Any] | None,
                                                                ComplexArray | None]:
    """The final summary (text, JSON, open-loop poles) from the rebuilt session, if it ended."""
    try:
        machine = rebuild_session(journal.events, config)
    except (GroundtuneError, ValueError, TypeError, KeyError):
        return None, None, None
    if machine.outcome is None:
        return None, None, None
    s = summarize(machine.outcome, machine.tuner_state, config.tuner)
    opened = (None if s.open_loop is None
              else np.linalg.eigvals(s.open_loop.a_matrix).astype(np.complex128))
    return format_summary(s), summary_json(s), opened


def _first_open_loop(points: Sequence[ManeuverPoint], journal: Journal,
                     config: SessionConfig) -> ComplexArray | None:
    """Open-loop poles from the first accepted model with its feedback removed."""
    feedback = config.tuner.feedback
    for entry in journal.entries:
        ev = entry.event
        if (isinstance(ev, ses.EstimateReady) and ev.observation.model is not None
                and feedback is not None and points):
            model = open_loop_model(ev.observation.model, feedback, points[0].gains)
            return np.linalg.eigvals(model.a_matrix).astype(np.complex128)
    return None


def _status(scan: _Scan) -> str:
    if scan.outcome is not None:
        o = scan.outcome
        verdict = "converged" if o.converged else "not converged"
        return (f"{verdict} ({o.state}): {o.reason}; {o.maneuvers_used} maneuvers used of "
                f"{o.excitations} flown, {o.flight_s:.0f} s of maneuver data")
    return f"session did not finish: the journal ends in state {scan.last_state!r}"


def report_data(journal: Journal, source: str = "") -> ReportData:
    """Collect the report's data from a journal read by :func:`read_journal`.

    Raises
    ------
    DataError
        If the header's scenario cannot be rebuilt, or no maneuver estimate is in the journal.
    """
    config = config_from_header(journal.header)
    scan = _scan(journal)
    notes = _identification_notes(journal)
    points = tuple(_point(i, scan.plans[i], scan.observations[i], notes.get(i))
                   for i in sorted(scan.observations) if i in scan.plans)
    if not points:
        raise DataError(f"{source or 'journal'}: no accepted maneuver estimate to report "
                        f"({len(journal.entries)} events, state {scan.last_state!r})")
    roles = {i + 1: p.role for i, p in scan.plans.items()}
    windows = tuple(WindowSpan(int(m) + 1, roles.get(int(m) + 1, "update"), float(a), float(b),
                               bool(ok), str(why)) for m, a, b, ok, why in scan.windows)
    text, js, opened = _summary(journal, config)
    if opened is None:
        opened = _first_open_loop(points, journal, config)
    stop = scan.stop
    final = (stop.metrics if stop is not None and stop.metrics is not None
             else scan.observations[points[-1].number - 1].metrics)
    tc = config.tuner
    name = journal.header.get("scenario", {}).get("raw", {}).get("scenario", {}).get("name")
    return ReportData(
        title=str(name or journal.header.get("scenario", {}).get("source", "session")),
        source=source, gain_names=tuple(tc.gain_names), metric_names=tuple(tc.metric_names),
        theta_names=_theta_names(journal, max(p.theta.size for p in points)),
        targets=tuple(map(float, tc.targets)), thresholds=tuple(map(float, tc.thresholds)),
        maneuvers=points, windows=windows, open_loop_poles=opened,
        final_gains=None if stop is None else tuple(map(float, stop.gains)),
        final_gain_sigmas=None if stop is None else _cov_sigmas(stop.gain_cov, len(stop.gains)),
        final_metrics=tuple(map(float, final.values)),
        final_metric_sigmas=_cov_sigmas(final.cov, len(final.values)),
        summary_text=text, summary=js, status=_status(scan))


# --- figure helpers --------------------------------------------------------------------------
def _new_figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")


def _color(role: str) -> tuple[float, float, float]:
    r, g, b = ROLE_COLORS.get(role, (0, 0, 0))
    return (r / 255.0, g / 255.0, b / 255.0)


def _role_legend(ax: Axes, roles: Sequence[str], also: Sequence[Any] = (),
                 **extra: str) -> None:
    """Legend: one entry per role present, ``extra`` label -> colour dashed lines, ``also``."""
    from matplotlib.lines import Line2D

    known = ("baseline", "perturbation", "update")
    order = [r for r in known if r in roles] + sorted(set(roles) - set(known))
    handles = [Line2D([], [], color=_color(r), marker="o", ls="", label=r) for r in order]
    handles += [Line2D([], [], color=c, ls="--", label=lab) for lab, c in extra.items()]
    ax.legend(handles=[*handles, *also], fontsize=8, loc="best")


def _errorbars(ax: Axes, data: ReportData, values: FloatArray, sigmas: FloatArray) -> None:
    """Per maneuver: the value and a ±2σ bar, coloured by role."""
    for point, v, s in zip(data.maneuvers, values, sigmas, strict=True):
        err = None if not np.isfinite(s) else _N_SIGMA * s
        ax.errorbar(point.number, v, yerr=err, fmt="o", color=_color(point.role), capsize=3,
                    ms=5)
    ax.set_xticks([p.number for p in data.maneuvers])
    ax.grid(True, alpha=0.3)


def _second_order_poles(zeta: FloatArray, omega_n: FloatArray) -> ComplexArray:
    """Upper root (Im ≥ 0) of s² + 2ζωn s + ωn² [rad/s] (real when ζ ≥ 1)."""
    z = np.asarray(zeta, dtype=np.float64)
    w = np.asarray(omega_n, dtype=np.float64)
    root = np.sqrt(z.astype(np.complex128) ** 2 - 1.0)
    root = np.where(root.imag < 0.0, -root, root)
    return (w * (-z + root)).astype(np.complex128)


def _zeta_wn_index(names: Sequence[str]) -> tuple[int, int] | None:
    iz = next((i for i, n in enumerate(names) if n in _ZETA_NAMES), None)
    iw = next((i for i, n in enumerate(names) if n in _OMEGA_NAMES), None)
    return None if iz is None or iw is None else (iz, iw)


def _region(zeta: float, omega_n: float, thr_z: float, thr_w: float, n: int = 40
            ) -> ComplexArray:
    """Closed outline (upper half) of ζ within ±thr_z and ωn within ±thr_w of the target."""
    z = np.linspace(zeta * (1 - thr_z), zeta * (1 + thr_z), n)
    w = np.linspace(omega_n * (1 - thr_w), omega_n * (1 + thr_w), n)
    zz = np.concatenate([z, np.full(n, z[-1]), z[::-1], np.full(n, z[0])])
    ww = np.concatenate([np.full(n, w[0]), w, np.full(n, w[-1]), w[::-1]])
    return _second_order_poles(zz, ww)


def _sigma_contour(point: ManeuverPoint, idx: tuple[int, int], n: int = 60) -> ComplexArray:
    """The ±2σ ellipse of (ζ, ωn) from R, mapped to the upper s-plane."""
    iz, iw = idx
    mean = point.metrics[[iz, iw]]
    cov = point.metric_cov[np.ix_([iz, iw], [iz, iw])]
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    phi = np.linspace(0.0, 2.0 * np.pi, n)
    ring = mean[:, None] + _N_SIGMA * (vecs * np.sqrt(np.clip(vals, 0.0, None))) @ np.vstack(
        [np.cos(phi), np.sin(phi)])
    return _second_order_poles(ring[0], np.clip(ring[1], 0.0, None))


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


def target_of(data: ReportData) -> tuple[float, float, float, float] | None:
    """(ζ target, ωn target [rad/s], ζ threshold, ωn threshold) when γ holds ζ and ωn."""
    idx = _zeta_wn_index(data.metric_names)
    if idx is None:
        return None
    iz, iw = idx
    return data.targets[iz], data.targets[iw], data.thresholds[iz], data.thresholds[iw]


def _draw_target(ax: Axes, data: ReportData) -> None:
    tgt = target_of(data)
    if tgt is None:
        return
    zeta, omega, thr_z, thr_w = tgt
    outline = _region(zeta, omega, thr_z, thr_w)
    for sign in (1.0, -1.0):
        ax.fill(outline.real, sign * outline.imag, color=_TARGET, alpha=0.25, lw=0.8,
                label="threshold region" if sign > 0 else None)
    pole = complex(_second_order_poles(np.array([zeta]), np.array([omega]))[0])
    ax.plot([pole.real] * 2, [pole.imag, -pole.imag], "+", color=_TARGET, ms=12, mew=2,
            label=f"target ζ={zeta:g}, ωn={omega:g}")


def _draw_maneuver_poles(ax: Axes, data: ReportData, *, label: bool) -> None:
    idx = _zeta_wn_index(data.metric_names)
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
    idx = _zeta_wn_index(data.metric_names)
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


def figure_metrics(data: ReportData) -> Figure:
    """Fig. 7: γ ±2σ per maneuver, the target (dashed) and the threshold band (shaded)."""
    n = len(data.metric_names)
    fig = _new_figure(6.0, 2.8 * n)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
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
    n = len(data.gain_names)
    fig = _new_figure(6.0, 2.8 * n)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    gains = np.array([p.gains for p in data.maneuvers])
    sigmas = np.array([p.gain_sigmas for p in data.maneuvers])
    for k, name in enumerate(data.gain_names):
        ax = axes[k]
        if data.final_gains is not None:
            g = data.final_gains[k]
            s = data.final_gain_sigmas[k] if data.final_gain_sigmas is not None else np.nan
            ax.axhline(g, color="k", ls="--", lw=1)
            if np.isfinite(s):
                ax.axhspan(g - _N_SIGMA * s, g + _N_SIGMA * s, color="k", alpha=0.1, lw=0)
        _errorbars(ax, data, gains[:, k], sigmas[:, k])
        ax.set_ylabel(name)
    axes[-1].set_xlabel("maneuver")
    extra = {"final ±2σ": "k"} if data.final_gains is not None else {}
    _role_legend(axes[0], [p.role for p in data.maneuvers], **extra)
    fig.suptitle(f"{data.title}: gains per maneuver ±2σ")
    return fig


# --- output ----------------------------------------------------------------------------------
def render_png(fig: Figure) -> bytes:
    """The figure as PNG bytes (Agg), at the module's resolution."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    return buf.getvalue()


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _pm(value: float, sigma: float) -> str:
    return f"{value:+.4f}" if not np.isfinite(sigma) else f"{value:+.4f} ± {_N_SIGMA * sigma:.4f}"


def _final_rows(data: ReportData) -> list[list[str]]:
    rows: list[list[str]] = []
    at = ""
    if data.final_gains is not None:
        sig = data.final_gain_sigmas or (float("nan"),) * len(data.final_gains)
        rows += [[n, _pm(g, s), ""] for n, g, s in zip(data.gain_names, data.final_gains, sig,
                                                        strict=True)]
    else:  # no stop decision: the last accepted maneuver, at the gains it flew
        last = data.maneuvers[-1]
        at = f"; maneuver {last.number} ({last.role}), the last accepted estimate"
        rows += [[n, f"{g:+.4f} ± n/a", f"flown in maneuver {last.number} ({last.role}); the "
                  "tuner did not stop"] for n, g in zip(data.gain_names, last.gains, strict=True)]
    for name, v, s, t, thr in zip(data.metric_names, data.final_metrics,
                                  data.final_metric_sigmas, data.targets, data.thresholds,
                                  strict=True):
        rows.append([name, _pm(v, s),
                     f"target {t:g} ± {100 * thr:g} % ({100 * (v / t - 1):+.1f} %){at}"])
    first = data.maneuvers[0]
    if np.isfinite(first.tau_s):
        se = f" ± {_N_SIGMA * first.tau_se_s * 1e3:.2f}" if np.isfinite(first.tau_se_s) else ""
        rows.append(["tau", f"{first.tau_s * 1e3:.2f}{se} ms",
                     f"equivalent delay, identified in maneuver {first.number}"])
    return rows


def _maneuver_rows(data: ReportData) -> list[list[str]]:
    by_number = {p.number: p for p in data.maneuvers}
    rows = []
    for w in data.windows:
        p = by_number.get(w.number) if w.accepted else None
        gains = ", ".join(f"{g:+.4f}" for g in p.gains) if p else ""
        metrics = ", ".join(_pm(float(v), float(s)) for v, s in
                            zip(p.metrics, p.metric_sigmas, strict=True)) if p else ""
        rows.append([str(w.number), w.role, f"{w.t0_s:.2f}-{w.t1_s:.2f}", gains, metrics,
                     "used" if w.accepted else f"not used: {w.reason}"])
    return rows


_CSS = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
        "padding:3px 8px;font-size:90%;text-align:left}th{background:#eee}"
        "img{max-width:100%;border:1px solid #ddd}figure{margin:2em 0}pre{background:#f6f6f6;"
        "padding:1em;overflow-x:auto}")


def html_page(data: ReportData, pngs: Mapping[str, bytes], notes: Sequence[str] = ()) -> str:
    """One self-contained HTML page: status, final table, maneuvers, figures (embedded PNG,
    each also linked to its file name in :data:`FIGURE_FILES`), and notes."""
    e = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>groundtune report: "
             f"{e(data.title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>groundtune session report: {e(data.title)}</h1>",
             f"<p>journal <code>{e(data.source)}</code></p><p><b>{e(data.status)}</b></p>",
             "<h2>Final values (±2σ)</h2>",
             _table(["quantity", "value", "note"], _final_rows(data)),
             "<h2>Maneuvers</h2>",
             _table(["#", "role", "window [s]", " ".join(data.gain_names),
                     " ".join(data.metric_names) + " (±2σ)", "estimate"], _maneuver_rows(data))]
    if data.summary_text:
        parts.append(f"<h2>Summary</h2><pre>{e(data.summary_text)}</pre>")
    for key, png in pngs.items():
        name = FIGURE_FILES[key]
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure id='{key}'><a href='{name}'><img alt='{name}' "
                     f"src='data:image/png;base64,{b64}'></a>"
                     f"<figcaption>{e(_CAPTIONS[key])} (<a href='{name}'>{name}</a>)"
                     "</figcaption></figure>")
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{e(n)}</li>" for n in notes) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(data: ReportData, out_dir: str | Path, series: Series | None = None,
                 *, notes: Sequence[str] = ()) -> ReportFiles:
    """Render Figs. 4-8 to PNG in ``out_dir`` and write ``report.html`` beside them.

    Fig. 4 needs ``series``; without it, it is skipped and the reason added to the notes.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    builders = {"fig5": figure_splane, "fig6": figure_theta, "fig7": figure_metrics,
                "fig8": figure_gains}
    all_notes = list(notes)
    pngs: dict[str, bytes] = {}
    if series is not None:
        pngs["fig4"] = render_png(figure_time_histories(data, series))
    elif not notes:
        all_notes.append("Fig. 4 skipped: no recorded signals given")
    for key, build in builders.items():
        pngs[key] = render_png(build(data))
    paths: dict[str, Path] = {}
    for key, png in pngs.items():
        paths[key] = out / FIGURE_FILES[key]
        paths[key].write_bytes(png)
    page = out / "report.html"
    page.write_text(html_page(data, pngs, all_notes), encoding="utf-8")
    return ReportFiles(paths, page, tuple(all_notes))
