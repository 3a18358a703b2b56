"""The report's data: a journaled session as a frozen :class:`ReportData`.

The accepted maneuvers, the stop and the outcome come from the session machine rebuilt from
the journal (:func:`groundtune.session.history.session_history`); the θ names and, when an
observation lacks them, θ with its covariance come from the driver's ``identification`` notes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.core.placement import open_loop_model
from groundtune.core.tuner import ManeuverPlan, Observation
from groundtune.errors import DataError
from groundtune.session.history import SessionHistory, WindowSpan, session_history
from groundtune.session.journal import Journal
from groundtune.session.summary import format_summary, summarize, summary_json
from groundtune.viz.splane import zeta_wn_index

__all__ = ["ManeuverPoint", "WindowSpan", "ReportData", "report_data", "target_of"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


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


def _summary(history: SessionHistory) -> tuple[str | None, dict[str, Any] | None,
                                               ComplexArray | None]:
    """The final summary (text, JSON, open-loop poles) when the session ended."""
    if history.outcome is None:
        return None, None, None
    s = summarize(history.outcome, history.machine.tuner_state, history.config.tuner)
    opened = (None if s.open_loop is None
              else np.linalg.eigvals(s.open_loop.a_matrix).astype(np.complex128))
    return format_summary(s), summary_json(s), opened


def _first_open_loop(points: Sequence[ManeuverPoint],
                     history: SessionHistory) -> ComplexArray | None:
    """Open-loop poles from the first accepted model with its feedback removed."""
    feedback = history.config.tuner.feedback
    for rec in history.records:
        if rec.observation.model is not None and feedback is not None and points:
            model = open_loop_model(rec.observation.model, feedback, points[0].gains)
            return np.linalg.eigvals(model.a_matrix).astype(np.complex128)
    return None


def _status(history: SessionHistory) -> str:
    if history.outcome is not None:
        o = history.outcome
        verdict = "converged" if o.converged else "not converged"
        return (f"{verdict} ({o.state}): {o.reason}; {o.maneuvers_used} maneuvers used of "
                f"{o.excitations} flown, {o.flight_s:.0f} s of maneuver data")
    return f"session did not finish: the journal ends in state {history.state!r}"


def report_data(journal: Journal, source: str = "") -> ReportData:
    """Collect the report's data from a journal read by :func:`read_journal`.

    Raises
    ------
    DataError
        If the header's scenario cannot be rebuilt, the events do not replay, or no maneuver
        estimate is in the journal.
    """
    history = session_history(journal)
    notes = _identification_notes(journal)
    points = tuple(_point(r.plan.index, r.plan, r.observation, notes.get(r.plan.index))
                   for r in history.records)
    if not points:
        raise DataError(f"{source or 'journal'}: no accepted maneuver estimate to report "
                        f"({len(journal.entries)} events, state {history.state!r})")
    text, js, opened = _summary(history)
    if opened is None:
        opened = _first_open_loop(points, history)
    stop = history.stop
    final = (stop.metrics if stop is not None and stop.metrics is not None
             else history.records[-1].observation.metrics)
    tc = history.config.tuner
    name = journal.header.get("scenario", {}).get("raw", {}).get("scenario", {}).get("name")
    return ReportData(
        title=str(name or journal.header.get("scenario", {}).get("source", "session")),
        source=source, gain_names=tuple(tc.gain_names), metric_names=tuple(tc.metric_names),
        theta_names=_theta_names(journal, max(p.theta.size for p in points)),
        targets=tuple(map(float, tc.targets)), thresholds=tuple(map(float, tc.thresholds)),
        maneuvers=points, windows=history.windows, open_loop_poles=opened,
        final_gains=None if stop is None else tuple(map(float, stop.gains)),
        final_gain_sigmas=None if stop is None else _cov_sigmas(stop.gain_cov, len(stop.gains)),
        final_metrics=tuple(map(float, final.values)),
        final_metric_sigmas=_cov_sigmas(final.cov, len(final.values)),
        summary_text=text, summary=js, status=_status(history))


def target_of(data: ReportData) -> tuple[float, float, float, float] | None:
    """(ζ target, ωn target [rad/s], ζ threshold, ωn threshold) when γ holds ζ and ωn."""
    idx = zeta_wn_index(data.metric_names)
    if idx is None:
        return None
    iz, iw = idx
    return data.targets[iz], data.targets[iw], data.thresholds[iz], data.thresholds[iw]
