"""The paper strategy on a synthetic closed loop whose metrics are known analytically."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _gt_synthetic_plant import (
    FEEDBACK,
    NAMES,
    NoisyPlant,
    a_closed,
    config,
    fly_session,
    gains_for,
    true_metrics,
)

from groundtune.core.placement import LinearModel, place_gains, predicted_sensitivity
from groundtune.core.tuner import (
    ManeuverPlan,
    MetricEstimate,
    Observation,
    Sensitivity,
    Stop,
    TunerConfig,
    TunerState,
    decide,
    record,
)
from groundtune.core.tuner_steps import (
    band_within_threshold,
    broyden_update,
    finite_difference_sensitivity,
    gauss_newton,
    pooled_estimate,
    within_threshold,
)
from groundtune.errors import IdentificationError, ScenarioError

TARGET = np.array([0.7, 5.0])


def _run(cfg: TunerConfig, plant: NoisyPlant, start: tuple[float, ...] = (0.0, 0.0)
         ) -> tuple[TunerState, Stop]:
    return fly_session(cfg, plant, start)


def test_paper_strategy_converges_on_a_nearly_noise_free_loop() -> None:
    # WHEN the identified model is off by 15 % in b (placement misses) and noise is 0.1 %
    state, stop = _run(config(), NoisyPlant((0.001, 0.001), b_error=0.85, seed=1))
    # THEN it converges, and the *true* metrics at the final gains are within 2 %
    assert stop.converged and stop.reason == "converged"
    assert np.all(np.abs(true_metrics(stop.gains) / TARGET - 1.0) < 0.02)
    np.testing.assert_allclose(stop.gains, gains_for(0.7, 5.0), rtol=0.05)
    roles = [r.plan.role for r in state.history]
    assert roles[:5] == ["baseline", "update", "perturbation", "perturbation", "update"]
    assert stop.gain_cov is not None and stop.gain_cov.shape == (2, 2)


def test_paper_sequence_with_an_exact_model_converges_after_placement() -> None:
    # exact model and a step limit that lets placement reach the target: 2 maneuvers
    state, stop = _run(config(max_step=(1.0, 0.3)), NoisyPlant((0.001, 0.001), 1.0, seed=2))
    assert stop.converged and len(state.history) == 2
    assert state.history[1].plan.proposal is not None
    assert state.history[1].plan.proposal.method == "pole_placement"


@pytest.mark.parametrize("strategy", ["paper", "statistical"])
def test_tau_is_estimated_once_then_held(strategy: str) -> None:
    # WHEN the strategy holds the delay, maneuver 1 estimates it and every later plan holds it
    state, _ = _run(config(strategy=strategy, max_maneuvers=8),
                    NoisyPlant((0.001, 0.001), 0.85, seed=3))
    assert len(state.history) >= 3
    assert state.history[0].plan.tau_s is None
    assert all(r.plan.tau_s == pytest.approx(0.049) for r in state.history[1:])


@pytest.mark.parametrize("strategy", ["paper", "statistical"])
def test_without_hold_tau_every_maneuver_estimates_the_delay(strategy: str) -> None:
    # WHEN hold_tau is off, no plan holds a delay: every identification estimates its own
    state, _ = _run(config(strategy=strategy, hold_tau=False, max_maneuvers=8),
                    NoisyPlant((0.001, 0.001), 0.85, seed=3))
    assert len(state.history) >= 3
    assert [r.plan.tau_s for r in state.history] == [None] * len(state.history)


def test_paper_noise_over_seeds_mostly_lands_near_the_target() -> None:
    # at the paper's noise (2.5 % / 2 % per maneuver) a point-estimate stop is noisy: judge by
    # the truth. Most sessions converge, and the true error is small in the median.
    errors, converged = [], 0
    for seed in range(20):
        _, stop = _run(config(), NoisyPlant((0.025, 0.02), 1.0, seed=seed))
        converged += stop.converged
        errors.append(float(np.max(np.abs(true_metrics(stop.gains) / TARGET - 1.0))))
    assert converged >= 10
    assert float(np.median(errors)) < 0.03


def test_gauss_newton_solves_a_linear_model_exactly() -> None:
    s = np.array([[0.4, -0.85], [-4.0, -36.0]])
    est = MetricEstimate(NAMES, np.array([0.8, 7.3]), np.diag([1e-4, 4e-2]))
    prop = gauss_newton(config(max_step=(10.0, 10.0), lower=(-9, -9), upper=(9, 9)),
                        (0.0, 0.0), est, Sensitivity(s, (0.0, 0.0), (0.0, 0.0), "backward"))
    np.testing.assert_allclose(s @ np.array(prop.gains_to), TARGET - est.values, atol=1e-12)
    m = s.T @ np.linalg.inv(est.cov) @ s
    np.testing.assert_allclose(prop.gain_cov, np.linalg.inv(m), rtol=1e-10)
    nu = TARGET - est.values
    j = 0.5 * nu @ np.linalg.inv(est.cov) @ nu + 0.5 * math.log(np.linalg.det(est.cov))
    assert prop.cost == pytest.approx(j)
    assert prop.step_scale == 1.0 and not prop.clipped


def test_gauss_newton_is_weighted_least_squares_when_overdetermined() -> None:
    cfg = config(metric_names=("a", "b", "c"), targets=(1.0, 2.0, 3.0),
                 thresholds=(0.02,) * 3, max_step=(10.0, 10.0), lower=(-9, -9), upper=(9, 9),
                 feedback=None)
    s = np.array([[1.0, 0.5], [0.2, 2.0], [1.0, 1.0]])
    r = np.diag([0.01, 0.04, 0.09])
    est = MetricEstimate(("a", "b", "c"), np.zeros(3), r)
    prop = gauss_newton(cfg, (0.0, 0.0), est, Sensitivity(s, (0.0, 0.0), (1.0, 1.0), "x"))
    w = np.diag(1.0 / np.sqrt(np.diag(r)))
    ref, *_ = np.linalg.lstsq(w @ s, w @ np.array([1.0, 2.0, 3.0]), rcond=None)
    np.testing.assert_allclose(prop.gains_to, ref, rtol=1e-10)


def test_step_limit_scales_the_whole_step_and_bounds_clip() -> None:
    s = np.array([[0.4, -0.85], [-4.0, -36.0]])
    est = MetricEstimate(NAMES, np.array([0.8, 7.3]), np.diag([1e-4, 4e-2]))
    sens = Sensitivity(s, (0.0, 0.0), (0.0, 0.0), "backward")
    free = gauss_newton(config(max_step=(10.0, 10.0), lower=(-9, -9), upper=(9, 9)),
                        (0.0, 0.0), est, sens)
    lim = gauss_newton(config(max_step=(0.01, 0.01), lower=(-9, -9), upper=(9, 9)),
                       (0.0, 0.0), est, sens)
    assert np.max(np.abs(lim.gains_to)) == pytest.approx(0.01)
    np.testing.assert_allclose(np.array(lim.gains_to) / lim.step_scale, free.gains_to)
    clipped = gauss_newton(config(max_step=(10.0, 10.0), lower=(-0.001, -0.001),
                                  upper=(0.001, 0.001)), (0.0, 0.0), est, sens)
    assert clipped.clipped and np.all(np.abs(clipped.gains_to) <= 0.001)


def _after_baseline(cfg: TunerConfig, gains: tuple[float, float], sigma: tuple[float, float],
                    model: LinearModel | None = None) -> ManeuverPlan:
    gamma = true_metrics(gains)
    obs = Observation(MetricEstimate(NAMES, gamma, np.diag((np.array(sigma) * gamma) ** 2)),
                      tau_s=0.05, model=model)
    st = record(TunerState(gains), ManeuverPlan(0, "baseline", gains, gains), obs)
    d = decide(cfg, st)
    assert isinstance(d, ManeuverPlan)
    return d


def test_perturbation_is_ten_percent_backward_for_a_large_gain() -> None:
    cfg = config(first_update="none", feedback=None)
    plan = _after_baseline(cfg, (0.5, 0.1), (0.001, 0.001))
    assert plan.role == "perturbation" and plan.perturbed == 0
    assert plan.delta == pytest.approx(-0.05)  # 10 % of 0.5, towards zero
    assert plan.gains == pytest.approx((0.45, 0.1))


def test_perturbation_floor_is_sized_from_the_metric_uncertainty() -> None:
    # the paper's trap: k_alpha = -0.038, 10 % is 0.0038 and moves gamma less than its noise
    cfg = config(first_update="none")
    k = (-0.038, 0.044)
    model = LinearModel(a_closed(k), np.array([-0.1, -40.0]))
    plan = _after_baseline(cfg, k, (0.025, 0.02), model)
    assert abs(plan.delta) > 0.0038 * 2  # much more than the bare 10 %
    assert plan.delta > 0.0  # backward = towards zero
    # THEN the finite difference it buys has the demanded signal-to-noise ratio (truth S)
    s_true = predicted_sensitivity(model, FEEDBACK, k, NAMES)[:, 0]
    r = np.diag((np.array([0.025, 0.02]) * true_metrics(k)) ** 2)
    snr = abs(plan.delta) * math.sqrt(s_true @ np.linalg.inv(r) @ s_true) / math.sqrt(2.0)
    assert snr == pytest.approx(cfg.strategy.floor_sigma, rel=1e-3)  # type: ignore[attr-defined]


def test_absolute_floor_applies_without_any_sensitivity_knowledge() -> None:
    cfg = config(first_update="none", feedback=None, perturbation_floor=(0.02, 0.005))
    plan = _after_baseline(cfg, (0.0, 0.0), (0.025, 0.02))
    assert plan.delta == pytest.approx(-0.02)  # gain at zero: backward = negative


def test_central_differences_are_exact_for_a_quadratic_and_backward_is_not() -> None:
    k = np.array([0.2, 0.1])

    def gamma(x: np.ndarray) -> np.ndarray:
        return np.array([x[0] ** 2 + x[1], 3.0 * x[1] ** 2 - x[0]])

    exact = np.array([[2 * k[0], 1.0], [-1.0, 6 * k[1]]])
    h = 0.05
    central = [(0, +h, gamma(k + [h, 0])), (0, -h, gamma(k - [h, 0])),
               (1, +h, gamma(k + [0, h])), (1, -h, gamma(k - [0, h]))]
    s_c = finite_difference_sensitivity(gamma(k), central, 2, "central", tuple(k))
    np.testing.assert_allclose(s_c.matrix, exact, atol=1e-12)
    backward = [(0, -h, gamma(k - [h, 0])), (1, -h, gamma(k - [0, h]))]
    s_b = finite_difference_sensitivity(gamma(k), backward, 2, "backward", tuple(k))
    assert np.max(np.abs(s_b.matrix - exact)) > 0.04


def test_central_strategy_flies_two_perturbations_per_gain_and_converges() -> None:
    state, stop = _run(config(differences="central"), NoisyPlant((0.001, 0.001), 0.85, seed=4))
    assert stop.converged
    pert = [r.plan for r in state.history[2:6]]
    assert [p.perturbed for p in pert] == [0, 0, 1, 1]
    assert pert[0].delta == pytest.approx(-pert[1].delta)


def test_statistical_stop_pools_repeats_until_the_band_fits() -> None:
    # WHEN the loop is exactly on target but each estimate has sigma = 1.5 %
    cfg = config(stop="statistical", first_update="none")
    k = tuple(gains_for(0.7, 5.0))
    state = TunerState(k)
    for _ in range(6):
        d = decide(cfg, state)
        if isinstance(d, Stop):
            break
        assert d.role == "baseline" and d.gains == k  # repeats, never moves
        g = true_metrics(d.gains)
        obs = Observation(MetricEstimate(NAMES, g, np.diag((0.015 * g) ** 2)), tau_s=0.05)
        state = record(state, d, obs)
    # THEN 2 sigma / sqrt(n) + 0 <= 2 % needs n = 3 maneuvers
    assert isinstance(d, Stop) and d.reason == "statistical" and len(state.history) == 3
    assert band_within_threshold(cfg, d.metrics, 2.0)  # type: ignore[arg-type]


def test_threshold_and_band_checks() -> None:
    cfg = config()
    on = MetricEstimate(NAMES, np.array([0.71, 5.05]), np.diag([1e-6, 1e-6]))
    assert within_threshold(cfg, on) and band_within_threshold(cfg, on, 2.0)
    wide = MetricEstimate(NAMES, np.array([0.71, 5.05]), np.diag([0.01**2, 1e-6]))
    assert within_threshold(cfg, wide) and not band_within_threshold(cfg, wide, 2.0)
    off = MetricEstimate(NAMES, np.array([0.72, 5.0]), np.diag([1e-6, 1e-6]))
    assert not within_threshold(cfg, off)


def test_pooled_estimate_is_inverse_variance_weighted() -> None:
    a = MetricEstimate(("x",), np.array([1.0]), np.array([[1.0]]))
    b = MetricEstimate(("x",), np.array([4.0]), np.array([[4.0]]))
    p = pooled_estimate([a, b])
    assert p.values[0] == pytest.approx(1.6) and p.cov[0, 0] == pytest.approx(0.8)


def test_budget_stop_reports_not_converged() -> None:
    state, stop = _run(config(max_maneuvers=3), NoisyPlant((0.001, 0.001), 0.85, seed=5))
    assert stop.reason == "budget" and not stop.converged and len(state.history) == 3


def test_pole_placement_places_the_poles_it_is_asked_for() -> None:
    model = LinearModel(a_closed((0.0, 0.0)), np.array([-0.1, -40.0]))
    k = place_gains(model, FEEDBACK, (0.0, 0.0), 0.7, 5.0)
    np.testing.assert_allclose(true_metrics(k), TARGET, rtol=1e-9)
    # from a model identified at non-zero gains, the same answer
    k1 = (0.2, 0.05)
    model1 = LinearModel(a_closed(k1), np.array([-0.1, -40.0]))
    np.testing.assert_allclose(place_gains(model1, FEEDBACK, k1, 0.7, 5.0), k, rtol=1e-9)


def test_record_refuses_out_of_order_maneuvers_and_config_validates() -> None:
    st = TunerState((0.0, 0.0))
    plan = ManeuverPlan(1, "baseline", (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="maneuver 1"):
        record(st, plan, NoisyPlant().fly((0.0, 0.0)))
    with pytest.raises(ScenarioError, match="max_step"):
        config(max_step=(0.1,))
    with pytest.raises(ScenarioError, match="differences"):
        config(differences="forward")


def test_gauss_newton_refuses_nan_sensitivity() -> None:
    est = MetricEstimate(NAMES, np.array([0.8, 7.3]), np.diag([1e-4, 4e-2]))
    sens = Sensitivity(np.full((2, 2), np.nan), (0.0, 0.0), (0.0, 0.0), "backward")
    with pytest.raises(IdentificationError, match="not finite"):
        gauss_newton(config(), (0.0, 0.0), est, sens)


def test_broyden_update_is_exact_along_the_step_and_unchanged_across_it() -> None:
    s = np.array([[1.0, 2.0], [3.0, 4.0]])
    dk = np.array([0.1, 0.0])
    dg = np.array([0.5, 0.2])
    new = broyden_update(s, dk, dg)
    np.testing.assert_allclose(new @ dk, dg, atol=1e-15)
    np.testing.assert_allclose(new @ np.array([0.0, 1.0]), s @ np.array([0.0, 1.0]))


@pytest.mark.parametrize("quick", ["broyden", "reuse"])
def test_iterating_on_a_known_sensitivity_needs_fewer_maneuvers_than_re_perturbing(
        quick: str) -> None:
    # a plant where the first step is step-limited, so several updates are needed
    cfg = dict(first_update="none", max_step=(0.1, 0.03), max_maneuvers=30)
    n = {}
    for mode in ("perturb", quick):
        state, stop = _run(config(sensitivity_update=mode, **cfg),
                           NoisyPlant((0.001, 0.001), 1.0, seed=6))
        assert stop.converged, mode
        assert np.all(np.abs(true_metrics(stop.gains) / TARGET - 1.0) < 0.02)
        n[mode] = len(state.history)
        if mode == quick:
            assert any(r.plan.proposal is not None and r.plan.proposal.sensitivity is not None
                       and r.plan.proposal.sensitivity.method == quick
                       for r in state.history)
    assert n[quick] < n["perturb"]


def test_open_loop_model_removes_the_declared_feedback() -> None:
    from groundtune.core.placement import open_loop_model

    k = (0.3, 0.07)
    ol = open_loop_model(LinearModel(a_closed(k), np.array([-0.1, -40.0])), FEEDBACK, k)
    np.testing.assert_allclose(ol.a_matrix, a_closed((0.0, 0.0)), atol=1e-12)
