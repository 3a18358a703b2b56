"""Where Monte Carlo tuning sessions go wrong, as pure functions of their run records.

- :func:`diagnose`: end categories, bias by role and by maneuver index, noise against the
  reported sigma, stop-test errors, Gauss-Newton steps and finite-difference sensitivities scored
  on the truth, rejections, airspeed drift.
- :func:`counterfactual_steps`: the Gauss-Newton updates replayed on the truth oracle with the
  measured S and gamma made exact (needs the oracle).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.evaluation.run_record import RunRecord
from groundtune.evaluation.variants import variant
from groundtune.session.scenario import Scenario

__all__ = ["Diagnosis", "diagnose", "format_diagnosis", "StepScore", "counterfactual_steps",
           "format_steps", "replayed_gains", "gn_quads"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Diagnosis:
    """Where a campaign's sessions go wrong (every number from the run records alone).

    Attributes
    ----------
    categories : (label, count): success, false convergence (noise or bias), not converged with
        the truth inside at some flown baseline/update (missed stop) or never, aborted.
    bias_by_role : (role, per metric mean of (estimate - truth) / truth, per metric mean z).
    bias_by_index : (maneuver index, per-metric mean relative error, count): drift over the
        flight.
    noise_rel_sd : per metric, standard deviation of (estimate - truth) / truth over all
        maneuvers, and the median reported sigma / truth.
    stop_errors : at every baseline/update: (estimate inside & truth outside, estimate outside
        & truth inside, both inside, n).
    steps : Gauss-Newton updates scored on the truth: (n, truth error reduced, overshoot =
        sign of the truth error flipped on some metric with a larger magnitude).
    sensitivity_rel_error : median relative error of the measured finite-difference S columns
        against the same finite differences of the truth (Frobenius norm, per column).
    rejection_reasons : (first words of the reason, count).
    airspeed : (rms deviation of the window-mean airspeed (start and end samples) from the
        campaign median [m/s], per metric the
        slope of the relative error against that deviation [1/(m/s)]) over all maneuvers.
    """

    categories: tuple[tuple[str, int], ...]
    bias_by_role: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...]
    bias_by_index: tuple[tuple[int, tuple[float, ...], int], ...]
    noise_rel_sd: tuple[tuple[str, float, float], ...]
    stop_errors: tuple[int, int, int, int]
    steps: tuple[int, int, int]
    sensitivity_rel_error: float
    rejection_reasons: tuple[tuple[str, int], ...]
    airspeed: tuple[float, tuple[float, ...]] = (math.nan, ())


def diagnose(records: Sequence[RunRecord]) -> Diagnosis:
    """Break a campaign's failures down (pure function of the run records)."""
    ests = [e for r in records for e in r.estimates if e.truth_metrics]
    return Diagnosis(
        categories=tuple(Counter(_category(r) for r in records).most_common()),
        bias_by_role=_bias_by_role(ests), bias_by_index=_bias_by_index(ests),
        noise_rel_sd=_noise(records[0].metric_names, ests),
        stop_errors=_stop_errors(records), steps=_steps(records),
        sensitivity_rel_error=_sensitivity_error(records),
        rejection_reasons=tuple(Counter(_short(reason) for r in records
                                        for _, reason in r.rejections).most_common(6)),
        airspeed=_airspeed(ests),
    )


def _airspeed(ests: Sequence[Any]) -> tuple[float, tuple[float, ...]]:
    sel = [e for e in ests if len(e.airspeed_m_s) == 2]
    if len(sel) < 3:
        return math.nan, ()
    v = np.array([0.5 * (e.airspeed_m_s[0] + e.airspeed_m_s[1]) for e in sel])
    dv = v - np.median(v)
    rel = np.array([_rel(e) for e in sel])
    slope = tuple(float(np.polyfit(dv, rel[:, i], 1)[0]) for i in range(rel.shape[1]))
    return float(np.sqrt(np.mean(dv ** 2))), slope


def _short(reason: str) -> str:
    return " ".join(reason.replace("identification failed: ", "").split()[:5])


def _category(r: RunRecord) -> str:
    if r.converged:
        return "success" if r.truth_within else "false convergence"
    if r.state != "done":
        return f"aborted ({_short(r.reason)})"
    visited = any(_inside(e.truth_metrics, r) for e in r.estimates if e.role != "perturbation")
    return ("not converged, truth was inside at a flown baseline/update" if visited
            else "not converged, truth never inside")


def _inside(values: Sequence[float], r: RunRecord) -> bool:
    from groundtune.evaluation.run_record import within

    return within(values, r.targets, r.thresholds)


def _rel(e: Any) -> FloatArray:
    t = np.asarray(e.truth_metrics, dtype=np.float64)
    return np.asarray((np.asarray(e.metrics) - t) / np.abs(t), dtype=np.float64)


def _z(e: Any) -> FloatArray:
    t = np.asarray(e.truth_metrics, dtype=np.float64)
    return np.asarray((np.asarray(e.metrics) - t) / np.asarray(e.metrics_sigma), dtype=np.float64)


def _bias_by_role(ests: Sequence[Any]) -> tuple[tuple[str, tuple[float, ...], tuple[float, ...]],
                                                 ...]:
    out = []
    for role in ("baseline", "update", "perturbation"):
        sel = [e for e in ests if e.role == role]
        if sel:
            out.append((role, tuple(float(x) for x in np.mean([_rel(e) for e in sel], axis=0)),
                        tuple(float(x) for x in np.mean([_z(e) for e in sel], axis=0))))
    return tuple(out)


def _bias_by_index(ests: Sequence[Any]) -> tuple[tuple[int, tuple[float, ...], int], ...]:
    by: dict[int, list[FloatArray]] = {}
    for e in ests:
        by.setdefault(e.index, []).append(_rel(e))
    return tuple((i, tuple(float(x) for x in np.mean(v, axis=0)), len(v))
                 for i, v in sorted(by.items()))


def _noise(names: Sequence[str], ests: Sequence[Any]) -> tuple[tuple[str, float, float], ...]:
    if len(ests) < 2:
        return ()
    rel = np.array([_rel(e) for e in ests])
    sig = np.array([np.asarray(e.metrics_sigma) / np.abs(e.truth_metrics) for e in ests])
    return tuple((n, float(np.std(rel[:, i], ddof=1)), float(np.median(sig[:, i])))
                 for i, n in enumerate(names))


def _stop_errors(records: Sequence[RunRecord]) -> tuple[int, int, int, int]:
    false_in = false_out = both = n = 0
    for r in records:
        for e in r.estimates:
            if e.role == "perturbation":
                continue
            est_in, tru_in = _inside(e.metrics, r), _inside(e.truth_metrics, r)
            n += 1
            false_in += est_in and not tru_in
            false_out += tru_in and not est_in
            both += est_in and tru_in
    return false_in, false_out, both, n


def _steps(records: Sequence[RunRecord]) -> tuple[int, int, int]:
    n = reduced = overshoot = 0
    for r in records:
        base = [e for e in r.estimates if e.role != "perturbation"]
        tgt, thr = np.asarray(r.targets), np.asarray(r.thresholds) * np.abs(r.targets)
        for a, b in zip(base, base[1:], strict=False):
            if b.role != "update" or b.index == 1 or a.gains == b.gains:
                continue  # maneuver 2 is the pole placement
            ea = (np.asarray(a.truth_metrics) - tgt) / thr
            eb = (np.asarray(b.truth_metrics) - tgt) / thr
            n += 1
            reduced += float(np.max(np.abs(eb))) < float(np.max(np.abs(ea)))
            overshoot += bool(np.any((np.sign(ea) != np.sign(eb)) & (np.abs(eb) > np.abs(ea))))
    return n, reduced, overshoot


def _sensitivity_error(records: Sequence[RunRecord]) -> float:
    errs: list[float] = []
    for r in records:
        ests = list(r.estimates)
        for i, e in enumerate(ests):
            if e.role != "perturbation":
                continue
            base = next((b for b in reversed(ests[:i]) if b.role != "perturbation"), None)
            if base is None:
                continue
            d = np.asarray(e.gains) - np.asarray(base.gains)
            j = int(np.argmax(np.abs(d)))
            col = (np.asarray(e.metrics) - np.asarray(base.metrics)) / d[j]
            tcol = (np.asarray(e.truth_metrics) - np.asarray(base.truth_metrics)) / d[j]
            scale = np.asarray(r.targets)
            if np.linalg.norm(tcol / scale) > 0:
                errs.append(float(np.linalg.norm((col - tcol) / scale)
                                  / np.linalg.norm(tcol / scale)))
    return float(np.median(errs)) if errs else math.nan


def format_diagnosis(d: Diagnosis, metric_names: Sequence[str]) -> str:
    """A plain-text report of :func:`diagnose`."""
    pct = "{:+.2f} %".format
    lines = ["where it goes wrong", "-------------------"]
    lines += [f"  {label}: {count}" for label, count in d.categories]
    lines.append("estimate bias vs truth by role (relative; in reported sigma):")
    lines += [f"  {role:<12} " + ", ".join(f"{n} {pct(100 * b)} ({z:+.2f} sigma)" for n, b, z in
                                            zip(metric_names, rel, zs, strict=True))
              for role, rel, zs in d.bias_by_role]
    lines.append("estimate bias by maneuver index (drift over the flight):")
    lines += [f"  #{i + 1:<3} n={c:<4} " + ", ".join(f"{n} {pct(100 * b)}" for n, b in
                                                     zip(metric_names, rel, strict=True))
              for i, rel, c in d.bias_by_index]
    lines.append("noise: sd of relative error, median reported sigma (relative):")
    lines += [f"  {n}: observed {100 * sd:.2f} %, reported {100 * rs:.2f} %"
              for n, sd, rs in d.noise_rel_sd]
    fi, fo, both, n = d.stop_errors
    lines.append(f"stop test at baselines/updates (n={n}): estimate in & truth out {fi}, "
                 f"estimate out & truth in {fo}, both in {both}")
    ns, red, over = d.steps
    lines.append(f"Gauss-Newton steps scored on the truth: {ns}, worst error reduced {red}, "
                 f"overshoot {over}")
    lines.append(f"finite-difference sensitivity columns: median relative error "
                 f"{100 * d.sensitivity_rel_error:.0f} % against the truth's")
    rms, slope = d.airspeed
    if slope:
        lines.append(f"airspeed during the windows: rms deviation {rms:.2f} m/s; relative error "
                     "per m/s: " + ", ".join(f"{n} {100 * b:+.2f} %" for n, b in
                                              zip(metric_names, slope, strict=True)))
    lines.append("rejections: " + (", ".join(f"{k} ({v})" for k, v in d.rejection_reasons)
                                   or "none"))
    return "\n".join(lines)


# --- counterfactual Gauss-Newton steps ----------------------------------------------------------


@dataclass(frozen=True)
class StepScore:
    """Gauss-Newton updates of a campaign replayed with parts of their input made exact.

    Each row: (case, n, median worst |truth - target| / threshold before the step, the same
    after (median, 90th percentile), steps whose truth lands inside every threshold). Cases:
    ``actual`` (the step flown), ``measured`` (recomputed here from the recorded S and gamma:
    the same gains as ``actual`` when the replay is faithful), ``true_S`` (the oracle's finite
    differences over the same perturbations, the measured gamma), ``true_gamma`` (the
    measured S, the oracle's gamma),
    ``true_S_true_gamma`` (both: what the finite-difference step itself does), ``newton`` (the
    oracle's local Jacobian and gamma: the exact Newton step).
    """

    rows: tuple[tuple[str, int, float, float, float, int], ...]


def counterfactual_steps(scenario: Scenario, records: Sequence[RunRecord], *,
                         max_runs: int = 30, h: float = 1e-3) -> StepScore:
    """Score every Gauss-Newton update (after two perturbations) of the first ``max_runs``
    records on the truth oracle, with the measured S and gamma replaced by the oracle's.

    Needs the oracle (about 5 evaluations of 0.05 s per step); the records must come from
    ``scenario`` (their strategy spec is applied) with backward differences on two gains.
    """
    from groundtune.evaluation.targets import truth_at, truth_hold

    setup = variant(scenario, records[0].strategy)
    cfg = setup.scenario.tuner_config()
    tau = truth_hold(setup)
    tgt, thr = np.asarray(cfg.targets), np.asarray(cfg.thresholds) * np.abs(cfg.targets)

    def oracle(k: FloatArray) -> FloatArray:
        return np.asarray(truth_at(setup, k, tau)[0], dtype=np.float64)

    cases = ("actual", "measured", "true_S", "true_gamma", "true_S_true_gamma", "newton")
    out: dict[str, list[tuple[float, float, bool]]] = {c: [] for c in cases}
    for r in records[:max_runs]:
        for quad in gn_quads(r):
            before = float(np.max(np.abs(np.asarray(quad[0].truth_metrics) - tgt) / thr))
            for c, k in replayed_gains(cfg, oracle, quad, h).items():
                err = np.abs(oracle(k) - tgt) / thr
                out[c].append((before, float(np.max(err)), bool(np.all(err <= 1.0))))
    rows = []
    for c in cases:
        v = np.asarray(out[c], dtype=np.float64).reshape(-1, 3)
        if v.shape[0]:
            rows.append((c, int(v.shape[0]), float(np.median(v[:, 0])),
                         float(np.median(v[:, 1])), float(np.percentile(v[:, 1], 90)),
                         int(v[:, 2].sum())))
    return StepScore(tuple(rows))


def replayed_gains(cfg: Any, oracle: Callable[[FloatArray], FloatArray],
                    quad: tuple[Any, Any, Any, Any], h: float) -> dict[str, FloatArray]:
    """Gains of one update recomputed with the measured S / gamma swapped for the oracle's."""
    from groundtune.core.tuner_steps import gauss_newton
    from groundtune.core.tuner_types import MetricEstimate, Sensitivity

    base, p1, p2, upd = quad
    kb = np.asarray(base.gains, dtype=np.float64)
    dk = np.array([p1.gains[0] - kb[0], p2.gains[1] - kb[1]])
    gm, gt = np.asarray(base.metrics), np.asarray(base.truth_metrics)
    s_est = np.column_stack([(np.asarray(p.metrics) - gm) / dk[j] for j, p in enumerate((p1, p2))])
    s_tru = np.column_stack([(np.asarray(p.truth_metrics) - gt) / dk[j]
                             for j, p in enumerate((p1, p2))])
    g0 = oracle(kb)
    s_loc = np.column_stack([(oracle(kb + h * e) - g0) / h for e in np.eye(kb.size)])
    cov = np.asarray(base.metrics_cov).reshape(gm.size, gm.size)

    def step(sens: FloatArray, gamma: FloatArray) -> FloatArray:
        est = MetricEstimate(cfg.metric_names, gamma, cov)
        s_obj = Sensitivity(sens, tuple(kb), tuple(dk), "counterfactual")
        return np.asarray(gauss_newton(cfg, tuple(kb), est, s_obj).gains_to)

    return {"actual": np.asarray(upd.gains), "measured": step(s_est, gm),
            "true_S": step(s_tru, gm),
            "true_gamma": step(s_est, gt), "true_S_true_gamma": step(s_tru, gt),
            "newton": step(s_loc, g0)}


def gn_quads(r: RunRecord) -> list[tuple[Any, Any, Any, Any]]:
    """(base, perturbation of gain 0, perturbation of gain 1, update) of each measured step."""
    e = list(r.estimates)
    quads = []
    for i in range(3, len(e)):
        base, p1, p2, upd = e[i - 3], e[i - 2], e[i - 1], e[i]
        if (upd.role == "update" and base.role != "perturbation" and p1.role == "perturbation"
                and p2.role == "perturbation" and len(base.gains) == 2
                and p1.gains[1] == base.gains[1] and p2.gains[0] == base.gains[0]
                and base.truth_metrics and p1.truth_metrics and p2.truth_metrics):
            quads.append((base, p1, p2, upd))
    return quads


def format_steps(s: StepScore) -> str:
    """A plain-text table of :func:`counterfactual_steps`."""
    lines = ["Gauss-Newton steps replayed on the truth (worst |truth - target| / threshold)",
             f"  {'case':<18} {'n':>4} {'before':>7} {'after med':>9} {'after p90':>9}  inside"]
    lines += [f"  {c:<18} {n:>4} {b:>7.2f} {a:>9.2f} {p:>9.2f}  {k}/{n}"
              for c, n, b, a, p, k in s.rows]
    return "\n".join(lines)
