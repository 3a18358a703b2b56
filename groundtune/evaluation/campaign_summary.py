"""The summary of a Monte Carlo campaign from its run records alone, and its tables.

- :func:`summarize`: the campaign metrics as a pure function of the run records:
  success (declared converged **and** the truth oracle within every threshold), false
  convergence (declared converged, truth outside), maneuvers and flight seconds to
  convergence (median, 90th percentile, max), coverage of the reported +-2 sigma bands of
  tau, theta, gamma and k against the truth (Wilson 95 % interval), the ratio of the reported
  sigma to the observed scatter, and the bias of the final metrics.
- :func:`format_summary`, :func:`format_brief`, :func:`format_side_by_side`: its plain-text
  tables (with the information bound when given).

Coverage conventions: a band "covers" when ``|estimate - truth| <= 2 sigma``. tau: the delay of
maneuver 1 against the oracle's delay at the start gains; theta and gamma: the estimate at the
final gains (gamma pooled over the maneuvers flown there, theta of the last one) against the
oracle at the final gains; k: the final gains with sigma from cov(k) = M^-1 of the last
Gauss-Newton step against the gains where the oracle meets the targets. ``per-maneuver`` rows
use every accepted maneuver's estimate against the oracle at its own gains, and ``maneuver N``
rows the same by the maneuver's number (1, 2, 3, 4+: with ``sign_pair_from = 2`` maneuver 1 is
the one flown as one record, the rest sign pairs; full table only).

The campaigns themselves are run by :mod:`groundtune.evaluation.montecarlo`, which re-exports
these names.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from groundtune.errors import ScenarioError
from groundtune.evaluation.information_bound import InformationBound
from groundtune.evaluation.run_record import RunRecord

__all__ = ["Rate", "Spread", "Coverage", "CampaignSummary", "HELD_SIGMA_RATIO", "is_held",
           "summarize", "wilson_interval", "format_summary", "format_brief",
           "format_side_by_side"]


# --- summary types ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rate:
    """A binomial proportion with its Wilson 95 % interval."""

    k: int
    n: int
    value: float
    lo: float
    hi: float


@dataclass(frozen=True)
class Spread:
    """Median, 90th percentile and maximum of a sample (NaN when empty)."""

    n: int
    median: float
    p90: float
    max: float


@dataclass(frozen=True)
class Coverage:
    """Coverage of the reported +-2 sigma bands of one quantity against the truth.

    Attributes
    ----------
    name : quantity (``tau_s``, ``theta.M_alpha``, ``gamma.zeta``, ``k.SAS_KQ``; a
        ``per-maneuver`` prefix for the rows over every accepted maneuver).
    rate : fraction of bands containing the truth.
    sigma_ratio : rms of the reported sigma over the standard deviation of (estimate - truth)
        (1 = calibrated, < 1 optimistic).
    robust_ratio : 1 / (1.4826 MAD of (estimate - truth) / sigma): the same, insensitive to a
        few outliers.
    bias, rel_bias : mean of (estimate - truth), and of (estimate - truth) / |truth|.
    bias_sigma : mean of (estimate - truth) / sigma (bias in units of the reported sigma).
    """

    name: str
    rate: Rate
    sigma_ratio: float
    robust_ratio: float
    bias: float
    rel_bias: float
    bias_sigma: float


@dataclass(frozen=True)
class CampaignSummary:
    """The campaign metrics (see the module doc).

    Attributes
    ----------
    scenario, strategy : what was run; runs : number of run records.
    converged, success : declared converged; converged and truth within the threshold.
    false_convergence : converged but truth outside, over all runs.
    false_given_converged : the same over the converged runs.
    truth_within : truth within the threshold at the final gains (declared or not).
    maneuvers, flight_s : excitations and maneuver seconds of the converged runs.
    maneuvers_all, flight_s_all : the same over every run.
    final_error : per metric, the spread of |truth - target| / target at the final gains.
    coverage : band coverage rows.
    ends : (reason, count) of how the sessions ended, most frequent first.
    rejections, refusals : total rejected estimates and safety refusals.
    wall_s : spread of the sessions' wall-clock times [s].
    """

    scenario: str
    strategy: str
    runs: int
    converged: Rate
    success: Rate
    false_convergence: Rate
    false_given_converged: Rate
    truth_within: Rate
    maneuvers: Spread
    flight_s: Spread
    maneuvers_all: Spread
    flight_s_all: Spread
    final_error: tuple[tuple[str, Spread], ...]
    coverage: tuple[Coverage, ...]
    ends: tuple[tuple[str, int], ...]
    rejections: int
    refusals: int
    wall_s: Spread


# --- summary ------------------------------------------------------------------------------------


def wilson_interval(k: int, n: int, z: float = 1.959964) -> Rate:
    """k successes out of n with the Wilson score interval (95 % by default)."""
    if n <= 0:
        return Rate(k, n, math.nan, math.nan, math.nan)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return Rate(k, n, p, max(0.0, centre - half), min(1.0, centre + half))


def _spread(values: Iterable[float]) -> Spread:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return Spread(0, math.nan, math.nan, math.nan)
    return Spread(int(v.size), float(np.median(v)), float(np.percentile(v, 90)), float(v.max()))


def summarize(records: Sequence[RunRecord]) -> CampaignSummary:
    """The campaign metrics from run records alone (pure; see the module doc).

    Raises
    ------
    ScenarioError
        If ``records`` is empty or mixes scenarios or strategies.
    """
    if not records:
        raise ScenarioError("no run records to summarize")
    if len({(r.scenario, r.strategy) for r in records}) > 1:
        raise ScenarioError("records mix scenarios or strategies: summarize each separately")
    n = len(records)
    conv = [r for r in records if r.converged]
    false = sum(1 for r in conv if not r.truth_within)
    r0 = records[0]
    return CampaignSummary(
        scenario=r0.scenario, strategy=r0.strategy, runs=n,
        converged=wilson_interval(len(conv), n),
        success=wilson_interval(sum(r.success for r in records), n),
        false_convergence=wilson_interval(false, n),
        false_given_converged=wilson_interval(false, len(conv)),
        truth_within=wilson_interval(sum(r.truth_within for r in records), n),
        maneuvers=_spread(r.maneuvers for r in conv), flight_s=_spread(r.flight_s for r in conv),
        maneuvers_all=_spread(r.maneuvers for r in records),
        flight_s_all=_spread(r.flight_s for r in records),
        final_error=_final_error(records), coverage=_coverage_rows(records),
        ends=tuple(Counter(_end_label(r) for r in records).most_common()),
        rejections=sum(len(r.rejections) for r in records),
        refusals=sum(len(r.refusals) for r in records),
        wall_s=_spread(r.wall_s for r in records),
    )


def _end_label(r: RunRecord) -> str:
    if r.stop_reason is not None:
        return f"{r.state}/{r.stop_reason}"
    return f"{r.state}: {r.reason.split(':')[0][:60]}"


def _final_error(records: Sequence[RunRecord]) -> tuple[tuple[str, Spread], ...]:
    r0 = records[0]
    out = []
    for i, name in enumerate(r0.metric_names):
        errs = [abs(r.truth_metrics[i] - r.targets[i]) / abs(r.targets[i]) for r in records
                if len(r.truth_metrics) > i]
        out.append((name, _spread(errs)))
    return tuple(out)


def _coverage(name: str, triples: Sequence[tuple[float, float, float]]) -> Coverage:
    """Coverage row from (estimate, sigma, truth) triples (non-finite ones skipped)."""
    t = np.asarray([x for x in triples if all(math.isfinite(v) for v in x)], dtype=np.float64)
    if t.size == 0:
        nan = math.nan
        return Coverage(name, wilson_interval(0, 0), nan, nan, nan, nan, nan)
    t = t.reshape(-1, 3)
    err = t[:, 0] - t[:, 2]
    inside = int(np.sum(np.abs(err) <= 2.0 * t[:, 1]))
    scatter = float(np.std(err, ddof=1)) if err.size > 1 else math.nan
    ratio = float(np.sqrt(np.mean(t[:, 1] ** 2))) / scatter if scatter > 0 else math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        z = err / t[:, 1]
        rel = err / np.abs(t[:, 2])
    mad = 1.4826 * float(np.median(np.abs(z - np.median(z)))) if z.size > 1 else math.nan
    return Coverage(name, wilson_interval(inside, int(err.size)), ratio,
                    1.0 / mad if mad > 0 else math.nan, float(np.mean(err)),
                    float(np.mean(rel)), float(np.mean(z)))


def _coverage_rows(records: Sequence[RunRecord]) -> tuple[Coverage, ...]:
    r0 = records[0]
    rows = [_coverage("tau_s", [(r.tau_s, r.tau_se_s, r.truth_tau_s) for r in records])]
    for i, name in enumerate(r0.theta_names):
        rows.append(_coverage(f"theta.{name}", [
            (r.final_theta[i], r.final_theta_sigma[i], r.truth_theta[i]) for r in records
            if len(r.final_theta) > i and len(r.truth_theta) > i]))
    for i, name in enumerate(r0.metric_names):
        rows.append(_coverage(f"gamma.{name}", [
            (r.final_metrics[i], r.final_sigma[i], r.truth_metrics[i]) for r in records
            if len(r.truth_metrics) > i]))
    for i, name in enumerate(r0.gain_names):
        rows.append(_coverage(f"k.{name}", [
            (r.final_gains[i], r.gain_sigma[i], r.truth_target_gains[i]) for r in records
            if len(r.truth_target_gains) > i]))
    rows.extend(_per_maneuver_rows(records))
    return tuple(rows)


def _per_maneuver_rows(records: Sequence[RunRecord]) -> list[Coverage]:
    r0 = records[0]
    ests = [e for r in records for e in r.estimates if e.truth_metrics]
    rows = []
    for i, name in enumerate(r0.metric_names):
        rows.append(_coverage(f"per-maneuver gamma.{name}", [
            (e.metrics[i], e.metrics_sigma[i], e.truth_metrics[i]) for e in ests]))
    for i, name in enumerate(r0.theta_names):
        rows.append(_coverage(f"per-maneuver theta.{name}", [
            (e.theta[i], e.theta_sigma[i], e.truth_theta[i]) for e in ests
            if len(e.theta) > i and len(e.truth_theta) > i]))
    for label, first, last in _NUMBER_GROUPS:
        group = [e for e in ests if first <= e.index + 1 <= last]
        rows.extend(_coverage(f"maneuver {label} gamma.{name}", [
            (e.metrics[i], e.metrics_sigma[i], e.truth_metrics[i]) for e in group])
            for i, name in enumerate(r0.metric_names) if group)
    return rows


#: The ``maneuver N`` coverage rows: (label, first, last maneuver number, 1-based).
_NUMBER_GROUPS = (("1", 1, 1), ("2", 2, 2), ("3", 3, 3), ("4+", 4, 10**9))


# --- tables -------------------------------------------------------------------------------------


def _pct(r: Rate, compact: bool = False) -> str:
    if r.n == 0:
        return "n/a"
    if compact:
        return f"{100 * r.value:.1f} % [{100 * r.lo:.0f}-{100 * r.hi:.0f}]"
    return f"{100 * r.value:5.1f} % [{100 * r.lo:.0f}-{100 * r.hi:.0f}] ({r.k}/{r.n})"


def _sp(s: Spread, unit: str = "") -> str:
    if s.n == 0:
        return "n/a"
    return f"{s.median:.4g} / {s.p90:.4g} / {s.max:.4g}{unit}"


#: Reported sigma / scatter at which a quantity counts as held (it did not vary across runs).
HELD_SIGMA_RATIO = 1000.0


def is_held(c: Coverage) -> bool:
    """Held or fixed across the runs (no scatter, or sigma >= HELD_SIGMA_RATIO x scatter): a
    coverage figure would be meaningless."""
    return c.rate.n >= 2 and (not math.isfinite(c.sigma_ratio)
                              or c.sigma_ratio >= HELD_SIGMA_RATIO)


def _cov_cell(c: Coverage, compact: bool) -> str:
    if compact:
        return f"{_pct(c.rate, True)} r{c.sigma_ratio:.2f} b{c.bias_sigma:+.2f}s"
    return (f"{_pct(c.rate)} sigma-ratio {c.sigma_ratio:.2f} (robust {c.robust_ratio:.2f}) "
            f"bias {100 * c.rel_bias:+.2f} % = {c.bias_sigma:+.2f} sigma")


def _summary_lines(s: CampaignSummary, compact: bool = False) -> list[tuple[str, str]]:
    lines = [
        ("runs", str(s.runs)),
        ("declared converged", _pct(s.converged, compact)),
        ("success (converged and truth in threshold)", _pct(s.success, compact)),
        ("false convergence (of all runs)", _pct(s.false_convergence, compact)),
        ("false convergence (of converged)", _pct(s.false_given_converged, compact)),
        ("truth in threshold at final gains (any end)", _pct(s.truth_within, compact)),
        ("maneuvers to convergence med/p90/max", _sp(s.maneuvers)),
        ("flight s to convergence med/p90/max", _sp(s.flight_s, " s")),
        ("maneuvers, all runs med/p90/max", _sp(s.maneuvers_all)),
    ]
    lines += [(f"|truth - target|/target {n} med/p90/max", _sp(sp)) for n, sp in s.final_error]
    rows = [c for c in s.coverage if not compact or c.name.split(".")[0] in
            ("tau_s", "gamma", "k", "per-maneuver gamma")]
    lines += [(f"coverage {c.name}", _cov_cell(c, compact)) for c in rows if not is_held(c)]
    held = [c.name for c in rows if is_held(c)]
    if held:
        lines.append(("held or fixed across runs (no coverage)", ", ".join(held)))
    lines += [("ends", ", ".join(f"{k} {v}" for k, v in s.ends)),
              ("rejected estimates / safety refusals", f"{s.rejections} / {s.refusals}"),
              ("session wall s med/p90/max", _sp(s.wall_s, " s"))]
    if compact:
        lines = [(k, v) for k, v in lines if k != "ends"]
    return lines


def format_summary(s: CampaignSummary, bound: InformationBound | None = None) -> str:
    """A plain-text table of one campaign (and the information bound)."""
    lines = _summary_lines(s)
    if bound is not None:
        lines += _bound_lines(bound)
    width = max(len(k) for k, _ in lines)
    head = f"{s.scenario} [{s.strategy}]"
    return "\n".join([head, "-" * len(head)] + [f"{k:<{width}}  {v}" for k, v in lines])


def format_brief(s: CampaignSummary, bound: InformationBound | None = None) -> str:
    """The few lines that answer "does it work": success, false convergence, flight time,
    and the coverage of the final metrics and gains (``format_summary`` has everything)."""
    lines = [("runs", str(s.runs)),
             ("success (converged, truth in threshold)", _pct(s.success)),
             ("false convergence (of all runs)", _pct(s.false_convergence)),
             ("flight s to convergence med/p90/max", _sp(s.flight_s, " s")),
             ("maneuvers to convergence med/p90/max", _sp(s.maneuvers))]
    final = [c for c in s.coverage if c.name.split(".")[0] in ("gamma", "k") and not is_held(c)]
    lines += [(f"±2σ coverage {c.name}", f"{_pct(c.rate, True)} (reported σ / scatter "
               f"{c.sigma_ratio:.2f})") for c in final]
    if bound is not None:
        lines.append(("Cramér-Rao bound, flight s", f"{bound.flight_s:.0f} s"))
    width = max(len(k) for k, _ in lines)
    head = f"{s.scenario} [{s.strategy}]"
    return "\n".join([head, "-" * len(head)] + [f"{k:<{width}}  {v}" for k, v in lines])


def _bound_lines(b: InformationBound) -> list[tuple[str, str]]:
    return [
        ("CRB target gains", ", ".join(f"{g:.4g}" for g in b.gains)),
        ("CRB sigma one maneuver", ", ".join(
            f"{n} {s:.4g} ({100 * s / abs(m):.2f} %)"
            for n, s, m in zip(b.metric_names, b.sigma_one, b.metrics, strict=True))),
        ("CRB maneuvers for 2 sigma in threshold", ", ".join(
            f"{n} {x:.2f}" for n, x in zip(b.metric_names, b.maneuvers_needed, strict=True))),
        ("CRB flight s for 2 sigma in threshold", f"{b.flight_s:.0f} s"),
    ]


def format_side_by_side(summaries: Sequence[CampaignSummary],
                        labels: Sequence[str] | None = None) -> str:
    """Several campaigns' tables as columns (same rows, compact cells).

    Coverage cells read ``rate [95 % interval] r<sigma ratio> b<bias in sigma>s``.
    """
    names = list(labels) if labels is not None else [s.strategy for s in summaries]
    cols = [dict(_summary_lines(s, compact=True)) for s in summaries]
    keys = [k for k, _ in _summary_lines(summaries[0], compact=True)]
    width = max(len(k) for k in keys)
    colw = [max(len(n), *(len(c.get(k, "")) for k in keys)) for n, c in
            zip(names, cols, strict=True)]
    head = f"{'':<{width}}  " + "  ".join(f"{n:<{w}}" for n, w in zip(names, colw, strict=True))
    rows = [f"{k:<{width}}  " + "  ".join(f"{c.get(k, ''):<{w}}" for c, w in
                                          zip(cols, colw, strict=True)) for k in keys]
    return "\n".join([head, "-" * len(head)] + rows)
