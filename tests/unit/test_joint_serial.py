"""The joint fit's metric bands under serially correlated maneuver errors
(``strategy.joint_serial = "hac"``, :mod:`groundtune.core.joint_serial`, issue 15).

In the 3 m/s SITL sessions consecutive maneuvers of one flight err alike (slow gusts, the
phugoid and the airspeed wander carry over); a band that treats them as independent is too
narrow. The synthetic maneuvers here have AR(1) errors in flight order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _gt_synthetic_plant import config
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal
from test_joint import P_THETA, theta_true
from test_joint_pooled_weights import _state

from groundtune.core.joint import fit_joint, predict
from groundtune.core.joint_serial import long_run_ratio, serial_factors, with_serial_scales
from groundtune.core.joint_weights import with_metric_scales
from groundtune.core.metrics import metric_function
from groundtune.core.strategies.model_based import joint_model_of
from groundtune.errors import DataError, ScenarioError


def _ar1(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    """n values of a stationary unit-variance AR(1) with lag-1 correlation rho."""
    e = rng.standard_normal(n) * math.sqrt(1.0 - rho**2)
    x0 = rng.standard_normal()
    # x[i] = rho x[i-1] + e[i] from x[0] = x0: a one-pole filter with its initial state
    x: np.ndarray = signal.lfilter([1.0], [1.0, -rho], e[1:], zi=[rho * x0])[0]
    return np.concatenate(([x0], x))


# --- the long-run variance ratio --------------------------------------------------------------

@settings(max_examples=25, deadline=None)
@given(rho=st.floats(0.0, 0.7), seed=st.integers(0, 2**32 - 1))
def test_the_ratio_recovers_the_long_run_variance_of_an_ar1(rho: float, seed: int) -> None:
    x = _ar1(np.random.default_rng(seed), 160_000, rho)
    want = (1.0 + rho) / (1.0 - rho)  # sum over all lags of rho^|l|
    # Bartlett with L = 80: bias <= 2 rho / (1 - rho)^2 / 81 (3.4 % at 0.7), sd ~ want sqrt(4L/3N)
    # = 2.6 % at N = 160 000: 15 % is > 4.5 sd beyond the bias for every example. (At N = 40 000,
    # 5.2 %, it was 2.3 sd: one random example in ~100 failed, a suite run in ~5 — ci94 did.)
    assert long_run_ratio(x, 80) == pytest.approx(want, rel=0.15)


def test_independent_residuals_keep_the_plain_factor_within_sampling_error() -> None:
    rng = np.random.default_rng(3)
    h = np.array([long_run_ratio(rng.standard_normal(2000), 4) for _ in range(200)])
    # sum of the Bartlett weights squared over N: sd of h - 1 about 2 sqrt(1.2 / 2000) = 0.05
    assert np.all(h >= 1.0) and np.all(h < 1.2) and np.mean(h) < 1.05


@settings(max_examples=50, deadline=None)
@given(u=st.lists(st.floats(-1e3, 1e3), min_size=0, max_size=60), lags=st.integers(1, 10))
def test_the_ratio_never_narrows(u: list[float], lags: int) -> None:
    assert long_run_ratio(u, lags) >= 1.0


def test_alternating_residuals_give_exactly_the_plain_factor() -> None:
    assert long_run_ratio(_ar1(np.random.default_rng(1), 500, -0.6), 4) == 1.0


def test_bad_lags_or_values_are_refused() -> None:
    with pytest.raises(DataError):
        long_run_ratio([1.0, 2.0], 0)
    with pytest.raises(DataError):
        long_run_ratio([1.0, math.nan], 2)


# --- through the joint fit ------------------------------------------------------------------

GAINS = [(0.0, 0.0), (-0.1, 0.05), (-0.05, 0.08), (-0.15, 0.06), (-0.12, 0.07)] * 8
RHO = 0.6  # lag-1 correlation of consecutive maneuvers' errors (per parameter)


def _correlated_thetas(rng: np.random.Generator) -> list[np.ndarray]:
    """theta_i = truth + L w_i, w AR(1) in flight order per component, L L' = P_THETA."""
    chol = np.linalg.cholesky(P_THETA)
    w = np.column_stack([_ar1(rng, len(GAINS), RHO) for _ in range(6)])
    return [theta_true(k) + chol @ wi for k, wi in zip(GAINS, w, strict=True)]


def _metric_z(serial: bool, lags: int = 4, runs: int = 300) -> np.ndarray:
    """(runs, 2) metric errors at GAINS[-1] in units of the predicted sigma."""
    rng = np.random.default_rng(21)
    g = metric_function("zeta_wn")
    f = np.ones(len(GAINS))
    covs = [P_THETA] * len(GAINS)
    z = []
    for _ in range(runs):
        ths = _correlated_thetas(rng)
        model = fit_joint(GAINS, ths, covs, GAINS[-1], 4.0, f)
        model = with_metric_scales(model, GAINS, ths, covs, f, "zeta_wn", 4.0)
        if serial:
            model = with_serial_scales(model, GAINS, ths, covs, f, "zeta_wn", lags)
        pred = predict(model, GAINS[-1], config(), "zeta_wn")
        z.append((pred.metrics.values - g(theta_true(GAINS[-1]))) / pred.metrics.sigma)
    return np.asarray(z)


def test_independent_bands_are_too_narrow_for_correlated_maneuvers() -> None:
    assert np.all(_metric_z(serial=False).std(axis=0) > 1.5)  # long-run ratio 4: sd ~ 2


def test_the_serial_factor_brings_the_bands_near_the_scatter() -> None:
    plain, hac = _metric_z(serial=False).std(axis=0), _metric_z(serial=True).std(axis=0)
    # measured 1.36 / 1.23 (plain 1.88 / 1.70). What is left: Bartlett's truncation at 4 lags
    # and the residuals' own correlation through the fit (18 parameters on 40 maneuvers at 5
    # gain sets absorb part of the slow error; more lags reach the fit's negative long-lag
    # residual correlation: 8 lags 1.39 / 1.25, 15 lags 1.50 / 1.34)
    assert np.all((hac > 0.9) & (hac < 1.45)), hac
    assert np.all(hac < 0.8 * plain), (hac, plain)


def test_the_serial_factor_only_widens_the_metric_scale() -> None:
    rng = np.random.default_rng(8)
    f = np.ones(len(GAINS))
    covs = [P_THETA] * len(GAINS)
    for _ in range(20):
        ths = [theta_true(k) + rng.multivariate_normal(np.zeros(6), P_THETA) for k in GAINS]
        model = with_metric_scales(fit_joint(GAINS, ths, covs, GAINS[-1], 4.0, f), GAINS, ths,
                                   covs, f, "zeta_wn", 4.0)
        wide = with_serial_scales(model, GAINS, ths, covs, f, "zeta_wn", 4)
        assert model.metric_scale is not None and wide.metric_scale is not None
        assert np.all(wide.metric_scale >= model.metric_scale)
        np.testing.assert_allclose(wide.metric_scale / model.metric_scale,
                                   serial_factors(model, GAINS, ths, covs, f, "zeta_wn", 4))


def test_flight_order_matters_not_the_set_of_residuals() -> None:
    rng = np.random.default_rng(2)
    f, covs = np.ones(len(GAINS)), [P_THETA] * len(GAINS)
    ordered, shuffled = [], []
    for _ in range(40):
        ths = _correlated_thetas(rng)
        model = fit_joint(GAINS, ths, covs, GAINS[-1], 4.0, f)
        ordered.append(serial_factors(model, GAINS, ths, covs, f, "zeta_wn", 4))
        perm = rng.permutation(len(GAINS))
        shuffled.append(serial_factors(model, [GAINS[i] for i in perm], [ths[i] for i in perm],
                                       covs, f, "zeta_wn", 4))
    assert np.all(np.mean(ordered, axis=0) > 1.5), np.mean(ordered, axis=0)
    assert np.all(np.mean(shuffled, axis=0) < 1.15), np.mean(shuffled, axis=0)


# --- the strategy's key ----------------------------------------------------------------------

@pytest.mark.parametrize("scale", ["theta", "metrics"])
def test_the_strategy_widens_only_when_its_config_says_hac(scale: str) -> None:
    ths = _correlated_thetas(np.random.default_rng(6))
    gains = [np.asarray(k) for k in GAINS]
    state = _state(gains, ths, [P_THETA] * len(GAINS))
    default = joint_model_of(config(strategy="model_based", joint_scale=scale), state)
    none = joint_model_of(config(strategy="model_based", joint_scale=scale,
                                 joint_serial="none"), state)
    hac = joint_model_of(config(strategy="model_based", joint_scale=scale, joint_serial="hac",
                                joint_serial_lags=6), state)
    assert (default.metric_scale is None) == (scale == "theta")
    if default.metric_scale is not None:
        np.testing.assert_array_equal(none.metric_scale, default.metric_scale)
    base = np.ones(2) if default.metric_scale is None else default.metric_scale
    assert hac.metric_scale is not None and np.all(hac.metric_scale > base)


@pytest.mark.parametrize("keys", [{"joint_serial": "ar1"}, {"joint_serial_lags": 0}])
def test_an_unknown_serial_model_or_no_lags_is_refused(keys: dict[str, object]) -> None:
    with pytest.raises(ScenarioError, match="joint_serial"):
        config(strategy="model_based", **keys)
