"""``[strategy] band_floor`` (issue 15): a relative one-sigma floor in the model_based stop bands.

sigma_eff = sqrt(sigma^2 + (band_floor |target|)^2) per metric in every stop band of the
model_based strategy (the joint design's and the structural mode's), nowhere else; 0 (the
default) is the old decision exactly. The references below are written out here, not taken
from the code under test.
"""

from __future__ import annotations

import copy
import math
import tomllib
from typing import Any

import numpy as np
import pytest
from _gt_synthetic_plant import NAMES, TAU_S, B, config, fly_session
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.joint import predict
from groundtune.core.metrics import estimate_metrics
from groundtune.core.placement import LinearModel
from groundtune.core.strategies.configs import ModelBasedConfig
from groundtune.core.strategies.model_based import joint_model_of
from groundtune.core.structural_mode import structural_pool_of
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Observation,
    Stop,
    TunerState,
    decide,
)
from groundtune.core.tuner_steps import band_within_threshold
from groundtune.errors import ScenarioError
from groundtune.session.scenario import SCENARIO_DIR, builtin_scenario, scenario_from_dict

TARGETS = (0.7, 5.0)
THRESHOLDS = (0.02, 0.02)


def _old_band(est: MetricEstimate, band_sigma: float) -> bool:
    """The stop band test as it was before the floor (reference)."""
    t = np.asarray(TARGETS)
    err = np.abs(est.values - t) + band_sigma * np.sqrt(np.diag(est.cov))
    return bool(np.all(err <= np.asarray(THRESHOLDS) * np.abs(t)))


def _floored_band(est: MetricEstimate, band_sigma: float, floor: float) -> bool:
    """The floored band test written out (reference)."""
    t = np.asarray(TARGETS)
    sd = np.sqrt(np.diag(est.cov) + (floor * t) ** 2)
    err = np.abs(est.values - t) + band_sigma * sd
    return bool(np.all(err <= np.asarray(THRESHOLDS) * np.abs(t)))


def _critical_floor(est: MetricEstimate, band_sigma: float) -> float:
    """The floor at which the first metric's band reaches its threshold edge (the band is
    inside for smaller floors, outside for larger ones); needs the band inside at 0."""
    t, tol = np.asarray(TARGETS), np.asarray(THRESHOLDS) * np.asarray(TARGETS)
    room = (tol - np.abs(est.values - t)) / band_sigma
    sd2 = np.diag(est.cov)
    assert np.all(room ** 2 > sd2)
    return float(np.min(np.sqrt(room ** 2 - sd2) / t))


rel = st.floats(-0.03, 0.03, allow_nan=False)
rel_sd = st.floats(1e-5, 0.02, allow_nan=False)


def _est(dz: float, dw: float, sz: float, sw: float, rho: float = 0.0) -> MetricEstimate:
    t = np.asarray(TARGETS)
    sd = np.array([sz, sw]) * t
    cov = np.array([[sd[0] ** 2, rho * sd[0] * sd[1]], [rho * sd[0] * sd[1], sd[1] ** 2]])
    return MetricEstimate(NAMES, t * (1.0 + np.array([dz, dw])), cov)


@given(rel, rel, rel_sd, rel_sd, st.floats(-0.9, 0.9), st.floats(0.5, 4.0))
def test_floor_zero_is_the_old_decision(dz: float, dw: float, sz: float, sw: float,
                                        rho: float, band_sigma: float) -> None:
    cfg = config(strategy="model_based")
    est = _est(dz, dw, sz, sw, rho)
    old = _old_band(est, band_sigma)
    assert band_within_threshold(cfg, est, band_sigma) == old
    assert band_within_threshold(cfg, est, band_sigma, 0.0) == old


@given(rel, rel, rel_sd, rel_sd, st.floats(0.0, 0.0079), st.floats(0.5, 2.5))
def test_the_floor_is_added_in_quadrature_and_only_narrows_the_stop(
        dz: float, dw: float, sz: float, sw: float, floor: float, band_sigma: float) -> None:
    cfg = config(strategy="model_based")
    est = _est(dz, dw, sz, sw)
    got = band_within_threshold(cfg, est, band_sigma, floor)
    assert got == _floored_band(est, band_sigma, floor)
    assert not got or _old_band(est, band_sigma)  # inside with the floor => inside without


@given(st.floats(0.001, 0.0079), st.floats(0.01, 0.99), st.sampled_from([0, 1]),
       st.sampled_from([-1.0, 1.0]), st.floats(1.0, 2.5))
def test_an_estimate_within_floor_times_band_sigma_of_the_edge_falls_outside(
        floor: float, frac: float, which: int, side: float, band_sigma: float) -> None:
    """A precise estimate (sigma 1e-6 of the target) at a distance d of the threshold edge,
    band_sigma sigma < d < band_sigma floor |target|: inside without the floor, outside with."""
    if band_sigma * floor >= 0.02:
        return
    sd = 1e-6
    d = band_sigma * sd + frac * band_sigma * (floor - sd)  # relative to the target
    off = [0.0, 0.0]
    off[which] = side * (0.02 - d)
    est = _est(off[0], off[1], sd, sd)
    cfg = config(strategy="model_based")
    assert band_within_threshold(cfg, est, band_sigma)
    assert not band_within_threshold(cfg, est, band_sigma, floor)


# --- the strategy's decisions ----------------------------------------------------------------


class _AffinePlant:
    """theta exactly affine in the gains (A - b k'), plus N(0, P) noise."""

    P = np.diag([0.05, 0.01, 0.01, 1.0, 0.2, 1.5]) ** 2
    A = np.array([[-2.0, 1.0], [-33.93, -9.68]])

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def fly(self, gains: tuple[float, ...]) -> Observation:
        a = self.A - np.outer(B, np.asarray(gains, dtype=float))
        th = (np.array([a[0, 0], a[0, 1], B[0], a[1, 0], a[1, 1], B[1]])
              + self.rng.multivariate_normal(np.zeros(6), self.P))
        m = estimate_metrics(th, self.P, "zeta_wn")
        loes = LinearModel(np.array([[th[0], th[1]], [th[3], th[4]]]), np.array([th[2], th[5]]))
        return Observation(MetricEstimate(m.names, m.values, m.cov), tau_s=TAU_S,
                           tau_se_s=0.001, model=loes, input_rms_rad=0.02, theta=th,
                           theta_cov=self.P)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_joint_stop_is_refused_just_above_the_critical_floor(seed: int) -> None:
    """A session that stops on the joint band (floor 0): at the same history a floor just
    below the one that puts its band on the edge still stops, one just above flies on."""
    state, stop = fly_session(config(strategy="model_based", max_maneuvers=25),
                              _AffinePlant(seed), limit=40)
    assert stop.converged and stop.reason == "statistical"
    cfg0 = config(strategy="model_based", max_maneuvers=25)
    model = joint_model_of(cfg0, state)
    pred = predict(model, state.history[-1].plan.gains, cfg0, "zeta_wn").metrics
    crit = _critical_floor(pred, 2.0)
    assert 0.0 < crit < 0.01
    below = decide(config(strategy="model_based", max_maneuvers=25, band_floor=0.98 * crit),
                   state)
    above = decide(config(strategy="model_based", max_maneuvers=25, band_floor=1.02 * crit),
                   state)
    assert isinstance(below, Stop) and below.converged and below.gains == stop.gains
    assert isinstance(above, ManeuverPlan)


def _structural_state() -> tuple[Any, TunerState]:
    """The structural mode's two-maneuvers-near-the-target stop (test_structural_mode):
    every maneuver's metrics those of the delayed loop of one airframe plus the feedback."""
    from groundtune.core.delayed_placement import delayed_metrics
    from groundtune.core.placement import FeedbackTerm, feedback_row

    fb = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
    a_ol, b = np.array([[-8.0, 1.1], [-16.0, -3.6]]), np.array([0.2, -67.0])

    def model(g: tuple[float, float]) -> LinearModel:
        return LinearModel(a_ol + np.outer(b, feedback_row(fb, g, 2)), b)

    def gamma(g: tuple[float, float]) -> np.ndarray:
        return delayed_metrics(model(g), fb, g, g, 0.05)

    target_gains = (-0.12, 0.06)
    targets = tuple(float(x) for x in gamma(target_gains))

    def rec(i: int, g: tuple[float, float], shift: tuple[float, float]) -> ManeuverRecord:
        v = gamma(g) * (1.0 + np.asarray(shift))
        obs = Observation(MetricEstimate(NAMES, v, np.diag((0.009 * gamma(g)) ** 2)),
                          tau_s=0.05, model=model(g))
        return ManeuverRecord(ManeuverPlan(i, "baseline" if i == 0 else "update", g, g), obs)

    state = TunerState((0.0, 0.0), (rec(0, (0.0, 0.0), (0.0, 0.0)),
                                    rec(1, (-0.116, 0.061), (0.0, 0.0)),
                                    rec(2, target_gains, (0.003, -0.003))))
    return targets, state


def test_the_structural_stop_takes_the_same_floor() -> None:
    targets, state = _structural_state()

    def cfg(floor: float) -> Any:
        return config(strategy="model_based", targets=targets, structural_width=0.2,
                      band_floor=floor)

    assert isinstance(decide(cfg(0.0), state), Stop)
    pool = structural_pool_of(cfg(0.0), state, 0.2, ModelBasedConfig().scale_prior_dof)
    assert pool is not None
    t, tol = np.asarray(targets), 0.02 * np.asarray(targets)
    room = (tol - np.abs(pool.metrics.values - t)) / 2.0
    crit = float(np.min(np.sqrt(room ** 2 - np.diag(pool.metrics.cov)) / t))
    assert 0.0 < crit < 0.01
    below, above = decide(cfg(0.98 * crit), state), decide(cfg(1.02 * crit), state)
    assert isinstance(below, Stop) and below.converged
    assert isinstance(above, ManeuverPlan) and "structural" in above.note


# --- the scenario key --------------------------------------------------------------------------

QUICK = tomllib.loads((SCENARIO_DIR / "paper_fr_pair.toml").read_text())


def _with_floor(value: Any, **strategy: Any) -> dict[str, Any]:
    raw = copy.deepcopy(QUICK)
    raw["strategy"] |= {"band_floor": value, **strategy}
    return raw


def test_the_key_reaches_the_strategy_and_defaults_to_off() -> None:
    quick = builtin_scenario("paper_fr_pair").tuner_config().strategy
    assert isinstance(quick, ModelBasedConfig) and quick.band_floor == 0.0
    got = scenario_from_dict(_with_floor(0.004), "x.toml").tuner_config().strategy
    assert isinstance(got, ModelBasedConfig) and got.band_floor == 0.004


@pytest.mark.parametrize(("value", "extra", "fragment"), [
    (-0.001, {}, "band_floor"),
    (math.inf, {}, "band_floor"),
    (0.02, {}, "below the threshold"),     # = the threshold
    (0.03, {}, "below the threshold"),     # above it
    (0.01, {}, "band_sigma times it"),     # 2 x 0.01 = the threshold: never inside
    (0.009, {"band_sigma": 2.5}, "band_sigma times it"),
])
def test_bad_values_are_refused(value: float, extra: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ScenarioError, match=fragment):
        scenario_from_dict(_with_floor(value, **extra), "x.toml")


def test_a_floor_just_below_the_limit_is_accepted() -> None:
    cfg = scenario_from_dict(_with_floor(0.0099), "x.toml").tuner_config()
    assert isinstance(cfg.strategy, ModelBasedConfig) and cfg.strategy.band_floor == 0.0099
    with pytest.raises(ScenarioError, match="band_floor"):
        ModelBasedConfig(band_floor=-1e-9)
