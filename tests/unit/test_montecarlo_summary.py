"""Summary metrics of a Monte Carlo campaign on hand-made run records (known answers)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from groundtune.errors import ScenarioError
from groundtune.evaluation.montecarlo import summarize, wilson_interval
from groundtune.evaluation.run_record import EstimateRecord, RunRecord, record_from_dict

TARGETS = (0.7, 5.0)
NAN2 = (math.nan, math.nan)


def make(seed: int, *, converged: bool, truth: tuple[float, float], maneuvers: int = 6,
         final: tuple[float, float] = TARGETS, sigma: tuple[float, float] = (0.01, 0.05),
         gains: tuple[float, float] = (-0.15, 0.066), gain_sigma: tuple[float, float] = NAN2,
         tau: tuple[float, float, float] = (0.05, 0.001, 0.05),
         strategy: str = "paper") -> RunRecord:
    """A run record with only what the summary reads filled in meaningfully."""
    est = EstimateRecord(0, "baseline", (0.0, 0.0), final, sigma, (sigma[0] ** 2, 0.0, 0.0,
                         sigma[1] ** 2), tau[0], tau[1], (), (), truth, ())
    return RunRecord(
        scenario="hand", strategy=strategy, seed=seed, state="done", converged=converged,
        reason="r", stop_reason="converged" if converged else "budget", maneuvers=maneuvers,
        maneuvers_used=maneuvers, flight_s=13.0 * maneuvers, vehicle_s=14.0 * maneuvers,
        gain_names=("KA", "KQ"), metric_names=("zeta", "omega_n_rad_s"), targets=TARGETS,
        thresholds=(0.02, 0.02), final_gains=gains, gain_sigma=gain_sigma,
        final_metrics=final, final_sigma=sigma, final_theta=(), final_theta_sigma=(),
        tau_s=tau[0], tau_se_s=tau[1], truth_metrics=truth, truth_theta=(),
        truth_tau_s=tau[2], truth_target_gains=(-0.15, 0.066), theta_names=(),
        estimates=(est,))


def test_wilson_interval_textbook_values() -> None:
    r = wilson_interval(0, 10)
    assert r.value == 0.0 and r.lo == 0.0
    assert r.hi == pytest.approx(0.2775, abs=5e-4)
    r = wilson_interval(5, 10)
    assert (r.lo, r.hi) == pytest.approx((0.2366, 0.7634), abs=5e-4)
    assert math.isnan(wilson_interval(0, 0).value)


def test_success_and_false_convergence() -> None:
    inside, outside = (0.71, 5.05), (0.75, 5.0)  # zeta 7 % off the target in the second
    records = [
        make(1, converged=True, truth=inside, maneuvers=5),    # success
        make(2, converged=True, truth=outside, maneuvers=7),   # false convergence
        make(3, converged=False, truth=inside, maneuvers=12),  # truth fine, not declared
        make(4, converged=False, truth=outside, maneuvers=12),
    ]
    s = summarize(records)
    assert s.runs == 4
    assert (s.converged.k, s.success.k, s.false_convergence.k) == (2, 1, 1)
    assert s.success.value == 0.25 and s.false_convergence.value == 0.25
    assert (s.false_given_converged.k, s.false_given_converged.n) == (1, 2)
    assert s.truth_within.k == 2
    assert (s.maneuvers.median, s.maneuvers.max) == (6.0, 7.0)
    assert s.flight_s.median == 78.0
    assert s.maneuvers_all.max == 12.0
    zeta_err = dict(s.final_error)["zeta"]
    assert zeta_err.max == pytest.approx(0.05 / 0.7)
    assert dict(s.ends) == {"done/converged": 2, "done/budget": 2}


def test_truth_exactly_on_the_threshold_counts_as_inside() -> None:
    edge = (0.7 * 1.02 - 1e-12, 5.0 * 0.98 + 1e-12)
    assert summarize([make(1, converged=True, truth=edge)]).success.k == 1
    nan_truth = make(2, converged=True, truth=NAN2)
    assert summarize([nan_truth]).false_convergence.k == 1


def test_coverage_sigma_ratio_and_bias() -> None:
    # errors on zeta of -1.9, -1, +1, +3 sigma (sigma 0.01): 3 of 4 inside +-2 sigma
    errs = (-0.019, -0.01, 0.01, 0.03)
    records = [make(i, converged=True, truth=(0.7, 5.0), final=(0.7 + e, 5.0))
               for i, e in enumerate(errs)]
    s = summarize(records)
    row = next(c for c in s.coverage if c.name == "gamma.zeta")
    assert (row.rate.k, row.rate.n) == (3, 4)
    mean = sum(errs) / 4
    sd = math.sqrt(sum((e - mean) ** 2 for e in errs) / 3)
    assert row.sigma_ratio == pytest.approx(0.01 / sd)
    assert row.bias == pytest.approx(mean)
    assert row.rel_bias == pytest.approx(mean / 0.7)
    assert row.bias_sigma == pytest.approx(mean / 0.01)
    per = next(c for c in s.coverage if c.name == "per-maneuver gamma.zeta")
    assert (per.rate.k, per.rate.n) == (3, 4)


def test_gain_coverage_skips_runs_without_gain_sigma() -> None:
    records = [make(1, converged=True, truth=TARGETS, gains=(-0.16, 0.066),
                    gain_sigma=(0.004, 0.001)),   # 2.5 sigma off in KA: outside
               make(2, converged=True, truth=TARGETS, gains=(-0.151, 0.066),
                    gain_sigma=(0.004, 0.001)),   # inside
               make(3, converged=True, truth=TARGETS)]  # no Gauss-Newton step: NaN sigma
    row = next(c for c in summarize(records).coverage if c.name == "k.KA")
    assert (row.rate.k, row.rate.n) == (1, 2)


def test_tau_coverage() -> None:
    records = [make(1, converged=False, truth=TARGETS, tau=(0.050, 0.001, 0.0515)),
               make(2, converged=False, truth=TARGETS, tau=(0.050, 0.001, 0.0525))]
    row = next(c for c in summarize(records).coverage if c.name == "tau_s")
    assert (row.rate.k, row.rate.n) == (1, 2)


def test_summarize_refuses_empty_and_mixed() -> None:
    with pytest.raises(ScenarioError, match="no run records"):
        summarize([])
    a = make(1, converged=True, truth=TARGETS)
    with pytest.raises(ScenarioError, match="mix"):
        summarize([a, replace(a, strategy="statistical")])


def test_record_json_round_trip_keeps_nan() -> None:
    rec = make(7, converged=True, truth=(0.71, 5.02))
    line = json.dumps(rec.to_dict(), allow_nan=False)  # strict JSON: NaN written as null
    back = record_from_dict(json.loads(line))
    assert back.seed == 7 and back.estimates[0].metrics == rec.estimates[0].metrics
    assert math.isnan(back.gain_sigma[0])
    assert back.success == rec.success


def _est(index: int, role: str, gains: tuple[float, float], metrics: tuple[float, float],
         truth: tuple[float, float]) -> EstimateRecord:
    return EstimateRecord(index, role, gains, metrics, (0.01, 0.05), (1e-4, 0.0, 0.0, 25e-4),
                          0.05, 0.0, (), (), truth, ())


def test_diagnosis_categories_stop_errors_and_steps() -> None:
    from groundtune.evaluation.montecarlo import diagnose

    far, near, inside = (0.80, 5.4), (0.74, 5.2), (0.705, 5.02)
    path = (
        _est(0, "baseline", (0.0, 0.0), (0.8, 7.3), (0.8, 7.3)),
        _est(1, "update", (-0.06, 0.05), far, far),
        _est(2, "perturbation", (-0.04, 0.05), (0.85, 5.3), (0.85, 5.3)),
        _est(3, "perturbation", (-0.06, 0.045), (0.82, 5.8), (0.82, 5.8)),
        _est(4, "update", (-0.13, 0.06), near, near),        # closer: error reduced
        _est(5, "perturbation", (-0.1, 0.06), (0.78, 5.0), (0.78, 5.0)),
        _est(6, "perturbation", (-0.13, 0.054), (0.75, 5.6), (0.75, 5.6)),
        _est(7, "update", (-0.16, 0.066), (0.70, 5.0), inside),  # estimate and truth inside
    )
    good = replace(make(1, converged=True, truth=inside), estimates=path)
    # declared converged on an estimate inside while the truth is 5 % off: false convergence
    bad_path = path[:7] + (_est(7, "update", (-0.16, 0.066), (0.70, 5.0), (0.735, 5.0)),)
    bad = replace(make(2, converged=True, truth=(0.735, 5.0)), estimates=bad_path)
    missed = replace(make(3, converged=False, truth=far), estimates=path[:5] + (
        _est(5, "update", (-0.15, 0.065), (0.75, 5.0), inside),))
    d = diagnose([good, bad, missed])
    cats = dict(d.categories)
    assert cats == {"success": 1, "false convergence": 1,
                    "not converged, truth was inside at a flown baseline/update": 1}
    est_in_truth_out, est_out_truth_in, both_in, n = d.stop_errors
    assert (est_in_truth_out, est_out_truth_in, both_in) == (1, 1, 1)
    assert n == 4 + 4 + 4  # the baselines and updates of the three runs
    steps, reduced, _ = d.steps
    assert steps == 6 and reduced >= 5  # updates after perturbations (placement excluded)


def test_a_held_quantity_gets_no_coverage_line_and_the_brief_is_short() -> None:
    from groundtune.evaluation.montecarlo import format_brief, format_summary, is_held

    # the delay identical in every run (held): its sigma is 1e5 times its scatter
    records = [make(i, converged=True, truth=(0.7 + 0.001 * i, 5.0 - 0.01 * i),
                    final=(0.7 + 0.002 * i, 5.0), tau=(0.05 + 1e-9 * i, 0.0004, 0.05))
               for i in range(1, 6)]
    summary = summarize(records)
    tau = next(c for c in summary.coverage if c.name == "tau_s")
    zeta = next(c for c in summary.coverage if c.name == "gamma.zeta")
    assert is_held(tau) and not is_held(zeta)
    full = format_summary(summary)
    assert "coverage tau_s" not in full and "coverage gamma.zeta" in full
    assert "held or fixed across runs (no coverage)" in full and "tau_s" in full
    brief = format_brief(summary)
    assert len(brief.splitlines()) <= 12 and "tau_s" not in brief
    assert "success" in brief and "false convergence" in brief and "gamma.zeta" in brief


def test_montecarlo_prints_the_brief_by_default_and_the_table_with_full(
        capsys: pytest.CaptureFixture[str]) -> None:
    from groundtune.cli import main

    assert main(["montecarlo", "paper_baseline", "--runs", "1", "--workers", "1",
                 "--no-progress"]) == 0
    brief = capsys.readouterr().out
    assert main(["montecarlo", "paper_baseline", "--runs", "1", "--workers", "1",
                 "--no-progress", "--full"]) == 0
    full = capsys.readouterr().out
    assert len(brief.splitlines()) <= 14 < len(full.splitlines())
    assert "where it goes wrong" in full and "where it goes wrong" not in brief


def test_per_maneuver_coverage_by_maneuver_number() -> None:
    """The ``maneuver N`` rows count each maneuver number's estimates apart (4+ together):
    here maneuver 1 misses (3 sigma off) in both runs and maneuvers 2 and 5 cover."""
    def run(seed: int) -> RunRecord:
        r = make(seed, converged=True, truth=TARGETS)
        first = replace(r.estimates[0], metrics=(0.73, 5.0))
        later = [replace(first, index=k, metrics=(0.71, 5.0)) for k in (1, 4)]
        return replace(r, estimates=(first, *later))
    s = summarize([run(1), run(2)])
    rows = {c.name: c for c in s.coverage}
    assert (rows["maneuver 1 gamma.zeta"].rate.k, rows["maneuver 1 gamma.zeta"].rate.n) == (0, 2)
    assert (rows["maneuver 2 gamma.zeta"].rate.k, rows["maneuver 2 gamma.zeta"].rate.n) == (2, 2)
    assert (rows["maneuver 4+ gamma.zeta"].rate.k, rows["maneuver 4+ gamma.zeta"].rate.n) == (2, 2)
    assert "maneuver 3 gamma.zeta" not in rows  # no estimate
    per = rows["per-maneuver gamma.zeta"]
    assert (per.rate.k, per.rate.n) == (4, 6)
