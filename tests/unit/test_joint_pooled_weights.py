"""The joint fit's pooled weights (``strategy.joint_weights = "pooled"``, issue 15 item 1).

In the 3 m/s SITL sessions each maneuver's residual-based covariance grows with its own
estimate's error (docs/turbulence.md, ``bench/turbulence_pooling.py``): GLS with the own
covariances then leans on the low estimates and the pooled estimate lands below the truth
although every maneuver is unbiased. The synthetic maneuvers here have that property (the
reported covariance scales with exp(+a z), z the maneuver's own omega_n error in sigma);
the own weights are biased, the pooled ones are not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _gt_synthetic_plant import config
from test_joint import P_THETA, theta_true

from groundtune.core.joint import fit_joint, locality_factors
from groundtune.core.joint_weights import pooled_covariances
from groundtune.core.metrics import metric_function
from groundtune.core.strategies.model_based import joint_model_of
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Observation,
    TunerState,
)
from groundtune.errors import DataError, ScenarioError

CENTRE = np.array([-0.12, 0.07])
MAX_STEP = np.array([0.3, 0.1])
WN = 1  # index of omega_n in zeta_wn


def _maneuvers(rng: np.random.Generator, n: int, slope: float
               ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """n maneuvers near CENTRE: theta = truth + N(0, P); reported cov P exp(slope z)."""
    g = metric_function("zeta_wn")
    gains = [CENTRE + rng.uniform(-0.1, 0.1, 2) * MAX_STEP for _ in range(n)]
    thetas, covs = [], []
    for k in gains:
        truth = theta_true(k)
        th = truth + rng.multivariate_normal(np.zeros(6), P_THETA)
        wn_err = g(th)[WN] / g(truth)[WN] - 1.0
        z = wn_err / 0.025  # about one sigma of omega_n at P_THETA
        thetas.append(th)
        covs.append(P_THETA * math.exp(slope * float(np.clip(z, -2.5, 2.5))))
    return gains, thetas, covs


def _mean_wn_error(weights: str, slope: float, runs: int = 200) -> float:
    rng = np.random.default_rng(11)
    g = metric_function("zeta_wn")
    errs = []
    for _ in range(runs):
        gains, thetas, covs = _maneuvers(rng, 20, slope)
        f = locality_factors(gains, CENTRE, MAX_STEP, 0.35)
        if weights == "pooled":
            covs = pooled_covariances(covs, f)
        model = fit_joint(gains, thetas, covs, CENTRE, 4.0, f)
        errs.append(g(model.theta0)[WN] / g(theta_true(CENTRE))[WN] - 1.0)
    return float(np.mean(errs))


def test_own_weights_that_grow_with_the_error_bias_the_pooled_estimate_low() -> None:
    # the mechanism measured in the gusts: with these 200 sessions the own weights give
    # -0.36 % (-0.52 % at slope 1.2), the pooled ones -0.02 %, as with honest equal covariances
    assert _mean_wn_error("own", slope=0.8) < -0.0025


def test_pooled_weights_are_unbiased_when_the_covariances_follow_the_errors() -> None:
    assert abs(_mean_wn_error("pooled", slope=0.8)) < 0.0015


def test_with_honest_equal_covariances_both_weights_agree() -> None:
    assert _mean_wn_error("own", 0.0) == pytest.approx(_mean_wn_error("pooled", 0.0), abs=1e-12)


def test_the_pooled_covariance_is_the_locality_weighted_mean() -> None:
    a, b = np.diag([1.0, 2.0]), np.diag([3.0, 6.0])
    got = pooled_covariances([a, b], [1.0, 3.0])  # weights 1 and 1/3
    expect = (a + b / 3.0) / (4.0 / 3.0)
    assert len(got) == 2
    for c in got:
        np.testing.assert_allclose(c, expect, rtol=1e-12)


@pytest.mark.parametrize("inflation", [[1.0], [1.0, math.inf], [1.0, 0.0], [1.0, -2.0]])
def test_bad_inflation_is_refused(inflation: list[float]) -> None:
    with pytest.raises(DataError):
        pooled_covariances([np.eye(2), np.eye(2)], inflation)


def _state(gains: list[np.ndarray], thetas: list[np.ndarray], covs: list[np.ndarray]
           ) -> TunerState:
    hist = []
    for i, (k, th, c) in enumerate(zip(gains, thetas, covs, strict=True)):
        plan = ManeuverPlan(i, "baseline" if i == 0 else "update", tuple(map(float, k)),
                            tuple(map(float, gains[max(i - 1, 0)])), None)
        obs = Observation(MetricEstimate(("zeta", "omega_n_rad_s"), np.array([0.7, 5.0]),
                                         np.eye(2) * 1e-4), theta=th, theta_cov=c)
        hist.append(ManeuverRecord(plan, obs))
    return TunerState(tuple(map(float, gains[0])), tuple(hist))


@pytest.mark.parametrize("weights", ["own", "pooled"])
def test_the_strategy_fits_with_the_weights_its_config_names(weights: str) -> None:
    rng = np.random.default_rng(3)
    gains, thetas, covs = _maneuvers(rng, 8, slope=0.8)
    cfg = config(strategy="model_based", joint_weights=weights)
    model = joint_model_of(cfg, _state(gains, thetas, covs))
    f = locality_factors(gains, gains[-1], cfg.max_step, cfg.strategy.locality)  # type: ignore[attr-defined]
    used = pooled_covariances(covs, f) if weights == "pooled" else covs
    expect = fit_joint(gains, thetas, used, gains[-1],
                       cfg.strategy.scale_prior_dof, f)  # type: ignore[attr-defined]
    np.testing.assert_allclose(model.theta0, expect.theta0, rtol=1e-12)
    other = fit_joint(gains, thetas, covs if weights == "pooled" else pooled_covariances(covs, f),
                      gains[-1], cfg.strategy.scale_prior_dof, f)  # type: ignore[attr-defined]
    assert not np.allclose(model.theta0, other.theta0, rtol=1e-6)


def test_an_unknown_weighting_is_refused() -> None:
    with pytest.raises(ScenarioError, match="joint_weights"):
        config(strategy="model_based", joint_weights="median")


# --- the variance factor per metric (strategy.joint_scale = "metrics") ----------------------

GAINS5 = [(0.0, 0.0), (-0.1, 0.05), (-0.05, 0.08), (-0.15, 0.06), (-0.12, 0.07)] * 4
B_NOISE = 3.0  # the b entries (which no metric depends on) scatter 3x their reported sigma


def _metric_z(scale: str, runs: int = 200) -> np.ndarray:
    """(runs, 2) predicted-metric errors at GAINS5[-1] in units of the predicted sigma."""
    from groundtune.core.joint import predict
    from groundtune.core.joint_weights import with_metric_scales

    rng = np.random.default_rng(5)
    actual = P_THETA.copy()
    actual[[2, 5], [2, 5]] *= B_NOISE**2
    g = metric_function("zeta_wn")
    ref = GAINS5[-1]
    z = []
    for _ in range(runs):
        ths = [theta_true(k) + rng.multivariate_normal(np.zeros(6), actual) for k in GAINS5]
        covs = [P_THETA] * len(GAINS5)
        f = np.ones(len(GAINS5))
        model = fit_joint(GAINS5, ths, covs, ref, 4.0, f)
        if scale == "metrics":
            model = with_metric_scales(model, GAINS5, ths, covs, f, "zeta_wn", 4.0)
        pred = predict(model, ref, config(), "zeta_wn")
        z.append((pred.metrics.values - g(theta_true(ref))) / pred.metrics.sigma)
    return np.asarray(z)


def test_one_theta_scale_inflates_the_metric_bands_by_the_noise_of_other_parameters() -> None:
    sd = _metric_z("theta").std(axis=0)
    assert np.all(sd < 0.7)  # the bands ~1.9x too wide: the b entries' chi-square inflates s^2


def test_the_metric_scales_follow_the_metrics_own_scatter() -> None:
    sd = _metric_z("metrics").std(axis=0)
    assert np.all((sd > 0.85) & (sd < 1.2)), sd


def test_metric_scales_with_honest_covariances_are_near_one() -> None:
    from groundtune.core.joint_weights import metric_variance_factors

    rng = np.random.default_rng(9)
    facs = []
    for _ in range(100):
        ths = [theta_true(k) + rng.multivariate_normal(np.zeros(6), P_THETA) for k in GAINS5]
        covs = [P_THETA] * len(GAINS5)
        model = fit_joint(GAINS5, ths, covs, GAINS5[-1], 4.0, np.ones(len(GAINS5)))
        facs.append(metric_variance_factors(model, GAINS5, ths, covs, np.ones(len(GAINS5)),
                                            "zeta_wn", 4.0))
    np.testing.assert_allclose(np.mean(facs, axis=0), 1.0, atol=0.1)


def test_an_infinite_prior_keeps_the_reported_metric_scale() -> None:
    from groundtune.core.joint_weights import metric_variance_factors

    ths = [theta_true(k) * 1.01 for k in GAINS5]
    covs = [P_THETA] * len(GAINS5)
    model = fit_joint(GAINS5, ths, covs, GAINS5[-1], math.inf)
    np.testing.assert_array_equal(
        metric_variance_factors(model, GAINS5, ths, covs, np.ones(len(GAINS5)), "zeta_wn",
                                math.inf), [1.0, 1.0])


def test_an_unknown_scale_is_refused() -> None:
    with pytest.raises(ScenarioError, match="joint_scale"):
        config(strategy="model_based", joint_scale="gamma")


@pytest.mark.parametrize("scale", ["theta", "metrics"])
def test_the_strategy_scales_the_metrics_as_its_config_names(scale: str) -> None:
    from groundtune.core.joint import predict

    rng = np.random.default_rng(4)
    gains, thetas, covs = _maneuvers(rng, 8, slope=0.0)
    cfg = config(strategy="model_based", joint_scale=scale)
    model = joint_model_of(cfg, _state(gains, thetas, covs))
    assert (model.metric_scale is None) == (scale == "theta")
    plain = fit_joint(gains, thetas, covs, gains[-1], cfg.strategy.scale_prior_dof,  # type: ignore[attr-defined]
                      locality_factors(gains, gains[-1], cfg.max_step,
                                       cfg.strategy.locality))  # type: ignore[attr-defined]
    got = predict(model, gains[-1], cfg, "zeta_wn").metrics.sigma
    ref = predict(plain, gains[-1], cfg, "zeta_wn").metrics.sigma
    if scale == "theta":
        np.testing.assert_allclose(got, ref, rtol=1e-12)
    else:
        np.testing.assert_allclose(got, ref * np.sqrt(model.metric_scale), rtol=1e-12)
        assert not np.allclose(got, ref, rtol=1e-3)
