"""Safety checks: bounds, step limit, predicted stability, estimate plausibility."""

from __future__ import annotations

import numpy as np
import pytest
from _gt_synthetic_plant import FEEDBACK, NAMES, B, a_closed, limits, true_metrics
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.placement import LinearModel, predict_loop
from groundtune.core.safety import check_estimate, check_update, require_plausible, require_safe
from groundtune.core.tuner import MetricEstimate, Observation, Sensitivity
from groundtune.errors import EstimateRejected, UnsafeGains

OPEN = LinearModel(a_closed((0.0, 0.0)), B)


def _est(values: tuple[float, float], rel: float = 0.02) -> MetricEstimate:
    v = np.array(values)
    return MetricEstimate(NAMES, v, np.diag((rel * np.abs(v) + 1e-9) ** 2))


def test_gains_inside_bounds_and_step_pass() -> None:
    v = check_update(limits(), (0.0, 0.0), (0.2, 0.05))
    assert v.ok and v.reasons == ()


def test_out_of_bounds_gain_is_refused_naming_it() -> None:
    v = check_update(limits(), (0.9, 0.0), (1.1, 0.0))
    assert not v.ok and "SAS_KALPHA = 1.1 outside [-1, 1]" in v.reasons[0]


def test_step_larger_than_max_step_is_refused_unless_first_write() -> None:
    v = check_update(limits(), (0.0, 0.0), (0.0, 0.15))
    assert not v.ok and "SAS_KQ step +0.15" in v.reasons[0]
    assert check_update(limits(), (0.0, 0.0), (0.0, 0.15), step_limited=False).ok


def test_non_finite_gain_is_refused() -> None:
    v = check_update(limits(), (0.0, 0.0), (float("nan"), 0.0))
    assert not v.ok and "not finite" in v.reasons[0]
    with pytest.raises(UnsafeGains, match="not finite"):
        require_safe(v)


def test_an_update_predicted_unstable_is_refused() -> None:
    k_new = (0.0, 0.3)
    # truth: this loop is unstable
    assert np.max(np.linalg.eigvals(a_closed(k_new)).real) > 0.0
    lim = limits(max_step=(1.0, 1.0))
    v = check_update(lim, (0.0, 0.0), k_new, model=OPEN, model_gains=(0.0, 0.0),
                     feedback=FEEDBACK, metrics=_est((0.8, 7.3)))
    assert not v.ok and any("not stable" in r for r in v.reasons)
    assert v.predicted_poles is not None and np.max(v.predicted_poles.real) > 0.0


def test_prediction_from_a_model_flown_at_other_gains_matches_the_truth() -> None:
    k0, k1 = (0.2, 0.05), (0.3, 0.08)
    loop = predict_loop(LinearModel(a_closed(k0), B), FEEDBACK, k0, k1, NAMES)
    np.testing.assert_allclose(loop.metrics, true_metrics(k1), rtol=1e-12)
    v = check_update(limits(), k0, k1, model=LinearModel(a_closed(k0), B), model_gains=k0,
                     feedback=FEEDBACK, metrics=_est(tuple(true_metrics(k0))))
    assert v.ok and v.predicted_metrics is not None


def test_low_predicted_damping_is_refused() -> None:
    v = check_update(limits(max_step=(1.0, 1.0), min_zeta=0.75), (0.0, 0.0), (0.4737, 0.1158),
                     model=OPEN, model_gains=(0.0, 0.0), feedback=FEEDBACK,
                     metrics=_est((0.8, 7.3)))
    assert not v.ok and "predicted zeta = 0.6999 outside [0.75, 5]" in v.reasons[0]


def test_linear_prediction_without_a_model() -> None:
    s = Sensitivity(np.array([[1.0, -10.0], [0.0, -36.0]]), (0.0, 0.0), (0.0, 0.0), "backward")
    ok = check_update(limits(), (0.0, 0.0), (0.0, 0.05), metrics=_est((0.8, 7.3)),
                      sensitivity=s)
    assert ok.ok and ok.predicted_metrics == pytest.approx([0.3, 5.5])
    bad = check_update(limits(), (0.0, 0.0), (0.0, 0.09), metrics=_est((0.8, 7.3)),
                       sensitivity=s)
    assert not bad.ok and "zeta" in bad.reasons[0]


def _obs(values: tuple[float, float], rel: float = 0.02, tau: float | None = 0.049,
         rms: float | None = 0.02) -> Observation:
    return Observation(_est(values, rel), tau_s=tau, input_rms_rad=rms)


def test_plausible_estimate_passes() -> None:
    assert check_estimate(limits(min_input_rms_rad=0.005), _obs((0.7, 5.0))).ok


@pytest.mark.parametrize(
    ("obs", "fragment"),
    [
        (_obs((float("nan"), 5.0)), "not finite"),
        (_obs((0.7, 5.0), rel=0.8), "too little excitation"),
        (_obs((-0.2, 5.0)), "non-physical"),
        (_obs((0.7, 5.0), tau=0.9), "delay 0.9"),
        (_obs((0.7, 5.0), rms=0.001), "stick rms"),
    ],
)
def test_implausible_estimates_are_rejected(obs: Observation, fragment: str) -> None:
    lim = limits(min_input_rms_rad=0.005)
    v = check_estimate(lim, obs)
    assert not v.ok and any(fragment in r for r in v.reasons)
    with pytest.raises(EstimateRejected, match="estimate rejected"):
        require_plausible(lim, obs)


@given(ref=st.tuples(st.floats(-1.0, 1.0), st.floats(-0.3, 0.3)),
       new=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)))
def test_nothing_outside_bounds_or_step_is_ever_approved(
        ref: tuple[float, float], new: tuple[float, float]) -> None:
    lim = limits()
    v = check_update(lim, ref, new)
    in_bounds = all(lim.lower[i] <= new[i] <= lim.upper[i] for i in range(2))
    small = all(abs(new[i] - ref[i]) <= lim.max_step[i] * (1 + 1e-9) for i in range(2))
    assert v.ok == (in_bounds and small)
