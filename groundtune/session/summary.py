"""The operator's final report of a tuning session: plain data first, then text and JSON.

Built from the session machine's outcome and the tuner's history, so a live session, an
in-process simulation and a journal replay report alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from groundtune.core.placement import LinearModel, open_loop_model
from groundtune.core.tuner import TunerConfig, TunerState
from groundtune.protocol.session import Outcome

__all__ = ["SessionSummary", "summarize", "format_summary", "summary_json"]


@dataclass(frozen=True)
class SessionSummary:
    """What the operator needs at the end.

    Attributes
    ----------
    outcome : how the session ended (state, converged, reason, restored, gains on the vehicle).
    basis : what the estimates below describe: ``"final"`` (the tuner's stop decision),
        ``"maneuver N (role)"``, the last accepted estimate of an interrupted session (the gains
        are those flown in that maneuver), or ``"none"`` when no estimate was accepted.
    gain_names, gains, gain_sigmas : those gains and 1σ from cov(k) = M⁻¹ (NaN: not known;
        ``gains`` is empty when ``basis`` is ``"none"``).
    metric_names, metrics, metric_sigmas, targets : γ at those gains, 1σ from R, and the targets.
    tau_s, tau_se_s : equivalent delay held from maneuver 1 [s].
    closed_loop, open_loop : identified model at those gains and with the feedback removed
        (None when not available).
    maneuvers : per maneuver (index, role, gains, metrics, sigmas).
    """

    outcome: Outcome
    gain_names: tuple[str, ...]
    gains: tuple[float, ...]
    gain_sigmas: tuple[float, ...]
    metric_names: tuple[str, ...]
    metrics: tuple[float, ...]
    metric_sigmas: tuple[float, ...]
    targets: tuple[float, ...]
    tau_s: float | None
    tau_se_s: float | None
    closed_loop: LinearModel | None
    open_loop: LinearModel | None
    maneuvers: tuple[dict[str, Any], ...]
    basis: str = "final"


def _final_model(state: TunerState, gains: tuple[float, ...]) -> LinearModel | None:
    for rec in reversed(state.history):
        if rec.plan.role != "perturbation" and np.allclose(rec.plan.gains, gains):
            return rec.observation.model
    return state.history[-1].observation.model if state.history else None


def _estimate(outcome: Outcome, history: tuple[Any, ...], state: TunerState | None,
              n: int) -> tuple[str, tuple[float, ...], tuple[float, ...], Any, Any]:
    """(basis, gains, 1σ, metrics, model) the summary reports, all of one maneuver's gains."""
    stop, nan = outcome.stop, (float("nan"),) * n
    if stop is not None:
        gsig = nan
        if stop.gain_cov is not None:
            gsig = tuple(float(s) for s in np.sqrt(np.clip(np.diag(stop.gain_cov), 0.0, None)))
        metrics = stop.metrics if stop.metrics is not None else (
            history[-1].observation.metrics if history else None)
        model = _final_model(state, stop.gains) if state is not None and history else None
        return "final", tuple(map(float, stop.gains)), gsig, metrics, model
    if not history:
        return "none", (), (), None, None
    last = history[-1]  # interrupted: the last accepted estimate, at the gains it flew
    basis = f"maneuver {last.plan.index + 1} ({last.plan.role})"
    return (basis, tuple(map(float, last.plan.gains)), nan, last.observation.metrics,
            last.observation.model)


def summarize(outcome: Outcome, state: TunerState | None, config: TunerConfig) -> SessionSummary:
    """Collect the final report from the machine's outcome and the tuner's history.

    Everything reported describes one set of gains: the final ones when the tuner stopped, else
    those of the last accepted maneuver; nothing is mixed across maneuvers.
    """
    history = state.history if state is not None else ()
    basis, gains, gsig, metrics, closed = _estimate(outcome, history, state,
                                                    len(config.gain_names))
    opened = None
    if closed is not None and config.feedback is not None:
        opened = open_loop_model(closed, config.feedback, gains)
    first = history[0].observation if history else None
    rows = tuple(
        {"index": r.plan.index + 1, "role": r.plan.role,
         "gains": [float(g) for g in r.plan.gains],
         "metrics": [float(v) for v in r.observation.metrics.values],
         "sigmas": [float(s) for s in r.observation.metrics.sigma]}
        for r in history)
    return SessionSummary(
        outcome=outcome, gain_names=tuple(config.gain_names), gains=gains,
        gain_sigmas=gsig, metric_names=tuple(config.metric_names),
        metrics=tuple(map(float, metrics.values)) if metrics is not None else (),
        metric_sigmas=tuple(map(float, metrics.sigma)) if metrics is not None else (),
        targets=tuple(map(float, config.targets)),
        tau_s=None if first is None else first.tau_s,
        tau_se_s=None if first is None else first.tau_se_s,
        closed_loop=closed, open_loop=opened, maneuvers=rows, basis=basis)


def _band(sigma: float, digits: int) -> str:
    """``± 2σ (2σ)`` or ``± n/a`` when the uncertainty is not known."""
    return f"± {2 * sigma:.{digits}f} (2σ)" if np.isfinite(sigma) else "± n/a"


def _model_lines(label: str, model: LinearModel | None) -> list[str]:
    if model is None:
        return [f"  {label}: n/a"]
    a, b = model.a_matrix, model.b_matrix
    poles = np.linalg.eigvals(a)
    pole_text = ", ".join(f"{p.real:+.3f}{p.imag:+.3f}j" for p in poles)
    return [f"  {label}: A = [[{a[0, 0]:+.3f}, {a[0, 1]:+.3f}], [{a[1, 0]:+.3f}, {a[1, 1]:+.3f}]]"
            f"  B = [{b[0]:+.3f}, {b[1]:+.3f}]", f"    poles {pole_text} rad/s"]


def format_summary(s: SessionSummary) -> str:
    """The final report as text (±2σ bands; "n/a" where nothing is known)."""
    o = s.outcome
    verdict = "CONVERGED" if o.converged else "NOT CONVERGED"
    lines = [f"{verdict} ({o.state}): {o.reason}",
             f"  maneuvers used {o.maneuvers_used} of {o.excitations} flown, "
             f"{o.flight_s:.0f} s of maneuver data"]
    if o.state != "done" or not o.converged:
        lines.append(f"  pre-session gains restored and confirmed: {'yes' if o.restored else 'NO'}")
    at = "final gains"
    if s.basis == "none":
        lines.append("  no maneuver estimate was accepted: nothing is known of the loop")
        at = "n/a"
    elif s.basis != "final":
        lines.append(f"  the tuner did not stop: estimates below are the last accepted one, "
                     f"{s.basis}, at the gains it flew")
        at = f"gains of {s.basis}"
    if not s.gains:
        lines += [f"  {name:<12} = n/a" for name in s.gain_names]
    for name, g, sg in zip(s.gain_names, s.gains, s.gain_sigmas, strict=False):
        lines.append(f"  {name:<12} = {g:+.4f} {_band(sg, 4)}")
    if not s.metrics:
        lines += [f"  {name:<14} = n/a  target {t:g}" for name, t in
                  zip(s.metric_names, s.targets, strict=True)]
    for name, v, sv, t in zip(s.metric_names, s.metrics, s.metric_sigmas, s.targets, strict=False):
        lines.append(f"  {name:<14} = {v:.4f} {_band(sv, 4)}  target {t:g} "
                     f"({100 * (v / t - 1):+.1f} %)")
    if s.tau_s is not None:
        se = f" {_band(s.tau_se_s, 4)}" if s.tau_se_s is not None else ""
        lines.append(f"  equivalent delay tau = {s.tau_s:.4f} s{se}")
    else:
        lines.append("  equivalent delay tau = n/a")
    lines += _model_lines(f"closed loop ({at})", s.closed_loop)
    lines += _model_lines("open loop (feedback removed)", s.open_loop)
    lines.append("  vehicle gains now: " + ", ".join(f"{n}={v:+.4f}" for n, v in o.vehicle_gains))
    return "\n".join(lines)


def _model_json(model: LinearModel | None) -> dict[str, Any] | None:
    if model is None:
        return None
    poles = np.linalg.eigvals(model.a_matrix)
    return {"A": model.a_matrix.tolist(), "B": model.b_matrix.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in poles]}


def summary_json(s: SessionSummary) -> dict[str, Any]:
    """The final report as one JSON-able object."""
    o = s.outcome
    return {
        "basis": s.basis, "state": o.state, "converged": o.converged, "reason": o.reason,
        "restored": o.restored,
        "maneuvers_used": o.maneuvers_used, "excitations": o.excitations, "flight_s": o.flight_s,
        "gains": dict(zip(s.gain_names, s.gains, strict=False)),
        "gain_sigmas": dict(zip(s.gain_names, s.gain_sigmas, strict=False)),
        "metrics": dict(zip(s.metric_names, s.metrics, strict=False)),
        "metric_sigmas": dict(zip(s.metric_names, s.metric_sigmas, strict=False)),
        "targets": dict(zip(s.metric_names, s.targets, strict=True)),
        "tau_s": s.tau_s, "tau_se_s": s.tau_se_s,
        "closed_loop": _model_json(s.closed_loop), "open_loop": _model_json(s.open_loop),
        "vehicle_gains": dict(o.vehicle_gains), "maneuvers": list(s.maneuvers),
    }
