"""The joint gain-parameterised LOES and the model_based strategy on synthetic data.

The synthetic closed loop (``_gt_synthetic_plant``) is ``A(k) = A - b k'`` with ``b`` fixed, so
theta(k) = [A11, A12, b1, A21, A22, b2](k) is exactly affine in the gains with the known slopes
d A_ij / d k_j = -b_i: the joint fit, its covariance, the metrics and their gain derivatives
are all scored against that closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _gt_synthetic_plant import TAU_S, B, config, fly_session, gains_for, true_metrics
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.joint import (
    fit_joint,
    gain_design_rank,
    levenberg_marquardt,
    locality_factors,
    metric_jacobian,
    predict,
    probability_inside,
)
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Observation,
    Stop,
    TunerState,
    decide,
)
from groundtune.errors import IdentificationError, ScenarioError
from groundtune.session.journal import decode, encode

TARGET = np.array([0.7, 5.0])
A_OL = np.array([[-2.0, 1.0], [-33.93, -9.68]])


def theta_true(k: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """theta at gains k of the synthetic loop (independent of the code under test)."""
    a = A_OL - np.outer(B, np.asarray(k, dtype=float))
    return np.array([a[0, 0], a[0, 1], B[0], a[1, 0], a[1, 1], B[1]])


SLOPES_TRUE = np.array([[-B[0], 0.0], [0.0, -B[0]], [0.0, 0.0],
                        [-B[1], 0.0], [0.0, -B[1]], [0.0, 0.0]])
P_THETA = np.diag([0.05, 0.01, 0.01, 1.0, 0.2, 1.5]) ** 2  # per-maneuver cov(theta)
GAINS = [(0.0, 0.0), (-0.1, 0.05), (-0.05, 0.08), (-0.15, 0.06), (-0.12, 0.07)]


def test_noise_free_affine_data_give_the_true_slopes_and_metrics() -> None:
    ths = [theta_true(k) for k in GAINS]
    model = fit_joint(GAINS, ths, [P_THETA] * len(GAINS), GAINS[-1], math.inf)
    np.testing.assert_allclose(model.slopes, SLOPES_TRUE, atol=1e-9)
    np.testing.assert_allclose(model.theta0, theta_true(GAINS[-1]), atol=1e-9)
    assert model.chi2 < 1e-12 and model.dof == 6 * 5 - 18
    k = np.array([-0.16, 0.068])
    pred = predict(model, k, config(), "zeta_wn")
    np.testing.assert_allclose(pred.metrics.values, true_metrics(k), rtol=1e-9)
    # d gamma / d k against a central difference of the exact metrics
    fd = np.column_stack([(true_metrics(k + e) - true_metrics(k - e)) / 2e-6
                          for e in np.eye(2) * 1e-6])
    np.testing.assert_allclose(pred.jacobian, fd, rtol=1e-5)


def test_the_joint_covariance_is_calibrated_over_repeated_experiments() -> None:
    rng = np.random.default_rng(7)
    k_eval = np.array([-0.13, 0.065])
    z = []
    for _ in range(300):
        ths = [theta_true(k) + rng.multivariate_normal(np.zeros(6), P_THETA) for k in GAINS]
        model = fit_joint(GAINS, ths, [P_THETA] * len(GAINS), GAINS[-1], math.inf)
        err = model.theta_at(k_eval) - theta_true(k_eval)
        z.append(err / np.sqrt(np.diag(model.theta_cov_at(k_eval))))
    sd = np.std(np.asarray(z), axis=0)
    assert np.all((sd > 0.85) & (sd < 1.15)), sd
    assert np.all(np.abs(np.mean(z, axis=0)) < 0.2)


def test_the_variance_factor_follows_the_scatter() -> None:
    # WHEN the reported covariances are 3x too large in sigma
    rng = np.random.default_rng(3)
    gains = GAINS * 4
    ths = [theta_true(k) + rng.multivariate_normal(np.zeros(6), P_THETA) for k in gains]
    model = fit_joint(gains, ths, [9.0 * P_THETA] * len(gains), gains[-1], 2.0)
    # THEN s^2 comes out near 1/9 (the prior weight of 2 dof pulls it up a little)
    assert 0.07 < model.scale < 0.2
    trusted = fit_joint(gains, ths, [9.0 * P_THETA] * len(gains), gains[-1], math.inf)
    assert trusted.scale == 1.0


def test_collinear_gains_are_not_identifiable() -> None:
    line = [(0.0, 0.0), (-0.1, 0.05), (-0.2, 0.1)]
    assert gain_design_rank(line) == 1 and gain_design_rank(GAINS) == 2
    with pytest.raises(IdentificationError, match="span 1 of 2"):
        fit_joint(line, [theta_true(k) for k in line], [P_THETA] * 3, line[-1])


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.3, 0.1), st.floats(-0.05, 0.15))
def test_metric_jacobian_matches_the_metric_map(ka: float, kq: float) -> None:
    th = theta_true((ka, kq))
    jac = metric_jacobian(th, "zeta_wn")
    fd = np.column_stack([(zeta_omega_n(th + e) - zeta_omega_n(th - e)) / 2e-7
                          for e in np.eye(6) * 1e-7])
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-8)


def test_levenberg_marquardt_finds_the_gains_of_the_target() -> None:
    ths = [theta_true(k) for k in GAINS]
    model = fit_joint(GAINS, ths, [P_THETA] * len(GAINS), GAINS[-1], math.inf)
    cfg = config()
    k = levenberg_marquardt(model, cfg, "zeta_wn", (0.0, 0.0))
    np.testing.assert_allclose(k, gains_for(0.7, 5.0), rtol=1e-6)


def test_locality_inflates_far_maneuvers_only() -> None:
    f = locality_factors([(0.0, 0.0), (0.1, 0.0), (0.3, 0.05)], (0.0, 0.0), (0.1, 0.05), 0.7)
    np.testing.assert_allclose(f, [1.0, 1.0 + (1 / 0.7) ** 4, 1.0 + (math.hypot(3, 1) / 0.7) ** 4])


def test_probability_inside_against_sampling() -> None:
    cov = np.array([[0.006**2, 0.3 * 0.006 * 0.04], [0.3 * 0.006 * 0.04, 0.04**2]])
    est = MetricEstimate(("zeta", "omega_n_rad_s"), np.array([0.705, 4.97]), cov)
    p = probability_inside(est, (0.7, 5.0), (0.02, 0.02))
    x = np.random.default_rng(0).multivariate_normal(est.values, cov, 400_000)
    inside = np.all(np.abs(x - TARGET) <= 0.02 * TARGET, axis=1)
    assert abs(p - float(np.mean(inside))) < 0.003


class AffinePlant:
    """Flies a maneuver: true theta + N(0, P), metrics and R by the identifier's UT."""

    def __init__(self, seed: int, scale: float = 1.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.p = P_THETA * scale

    def fly(self, gains: tuple[float, ...]) -> Observation:
        from groundtune.core.metrics import estimate_metrics
        from groundtune.core.placement import LinearModel

        th = theta_true(gains) + self.rng.multivariate_normal(np.zeros(6), self.p)
        m = estimate_metrics(th, self.p, "zeta_wn")
        a = np.array([[th[0], th[1]], [th[3], th[4]]])
        return Observation(MetricEstimate(m.names, m.values, m.cov), tau_s=TAU_S,
                           tau_se_s=0.001, model=LinearModel(a, np.array([th[2], th[5]])),
                           input_rms_rad=0.02, theta=th, theta_cov=self.p)


def _fly(seed: int, **over: object) -> tuple[TunerState, Stop]:
    cfg = config(**{"strategy": "model_based", "max_maneuvers": 25, **over})
    return fly_session(cfg, AffinePlant(seed), limit=40)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_model_based_converges_and_the_truth_is_inside(seed: int) -> None:
    state, stop = _fly(seed)
    assert stop.converged and stop.reason == "statistical"
    assert np.all(np.abs(true_metrics(stop.gains) / TARGET - 1.0) < 0.02)
    assert stop.gains == state.history[-1].plan.gains  # the last maneuver confirms them
    assert stop.probability_inside is not None and stop.probability_inside > 0.95
    roles = [r.plan.role for r in state.history]
    assert roles[:3] == ["baseline", "update", "update"]  # placement, then placement again
    assert gain_design_rank([r.plan.gains for r in state.history[:3]]) == 2


@pytest.mark.parametrize("hold", [True, False])
def test_model_based_holds_the_delay_only_when_asked(hold: bool) -> None:
    state, _ = _fly(5, hold_tau=hold)
    assert len(state.history) >= 3 and state.history[0].plan.tau_s is None
    later = [r.plan.tau_s for r in state.history[1:]]
    assert later == ([pytest.approx(TAU_S)] * len(later) if hold else [None] * len(later))


def test_a_collinear_second_placement_is_tilted_across_the_gains_flown() -> None:
    """On the affine plant the placement from maneuver 2 continues along the line from
    maneuver 1 (both limited by max_step toward the same gains), which would leave the joint
    model unidentifiable: maneuver 3 keeps approaching but is tilted across that line by the
    probe's length, still toward the target from the start gains."""
    state, _ = _fly(7)
    third = state.history[2].plan
    assert third.role == "update" and "tilted" in third.note
    unit = np.asarray(config().max_step)
    k = np.array([r.plan.gains for r in state.history[:3]]) / unit
    line = (k[1] - k[0]) / np.linalg.norm(k[1] - k[0])
    step = k[2] - k[1]
    across = step - (step @ line) * line
    assert np.linalg.norm(across) > 0.1 and np.all(np.abs(step) <= 1.0 + 1e-9)
    err = [float(np.max(np.abs(true_metrics(r.plan.gains) / TARGET - 1.0)))
           for r in state.history[:3]]
    assert err[2] < err[0]  # still toward the target from the start gains


def test_decisions_replay_from_the_history_and_journal() -> None:
    state, stop = _fly(4)
    cfg = config(strategy="model_based", max_maneuvers=25)
    for i, rec in enumerate(state.history):
        again = decide(cfg, TunerState(state.start_gains, state.history[:i]))
        assert isinstance(again, ManeuverPlan) and again.gains == rec.plan.gains
    restored = tuple(ManeuverRecord(decode(encode(r.plan)), decode(encode(r.observation)))
                     for r in state.history)
    final = decide(cfg, TunerState(state.start_gains, restored))
    assert isinstance(final, Stop) and final.gains == stop.gains
    assert final.probability_inside == stop.probability_inside


def test_without_a_feedback_structure_probes_move_orthogonally_to_the_gains_flown() -> None:
    state, stop = _fly(5, feedback=None)
    probes = [r.plan for r in state.history if r.plan.role == "perturbation"]
    assert [p.index for p in probes[:2]] == [1, 2]
    unit = np.asarray(config().max_step)
    k = np.array([r.plan.gains for r in state.history[:3]]) / unit
    assert gain_design_rank(k) == 2
    assert abs(float((k[1] - k[0]) @ (k[2] - k[1]))) < 1e-9  # orthogonal in max_step units
    assert stop.converged


def test_the_budget_ends_it_unconverged() -> None:
    _, stop = _fly(6, max_maneuvers=3)
    assert not stop.converged and stop.reason == "budget"


def test_bad_model_based_knobs_are_refused() -> None:
    with pytest.raises(ScenarioError, match="strategy 'newton'"):
        config(strategy="newton")
    with pytest.raises(ScenarioError, match="band_sigma"):
        config(strategy="model_based", band_sigma=0.0)


def test_observation_from_identification_carries_theta_and_its_covariance() -> None:
    from types import SimpleNamespace

    from groundtune.core.tuner import observation_from_identification

    th = theta_true((-0.1, 0.05))
    a = np.array([[th[0], th[1]], [th[3], th[4]]])
    ident = SimpleNamespace(
        metrics=SimpleNamespace(names=("zeta", "omega_n_rad_s"), values=true_metrics((-0.1, 0.05)),
                                cov=np.eye(2) * 1e-4),
        delay=SimpleNamespace(tau_s=TAU_S, se_s=0.001),
        loes=SimpleNamespace(theta=th, cov=P_THETA, a_matrix=a,
                             b_matrix=np.array([[th[2]], [th[5]]])))
    obs = observation_from_identification(ident, 0.02)
    assert obs.theta is not None and obs.theta_cov is not None
    np.testing.assert_array_equal(obs.theta, th)
    np.testing.assert_array_equal(obs.theta_cov, P_THETA)


def test_first_update_none_never_places_poles_before_the_joint_model_exists() -> None:
    state, _ = _fly(5, first_update="none")
    plans = [r.plan for r in state.history[:3]]
    assert [p.role for p in plans] == ["baseline", "perturbation", "perturbation"]
    assert all(p.proposal is None for p in plans)
