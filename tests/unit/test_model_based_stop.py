"""The model_based stop needs the flown point itself: its own estimate inside the threshold and
``min_support`` maneuvers' worth of data there, not only the joint model's band.

On the affine synthetic plant of ``test_joint`` (theta exactly affine in the gains): a converged
history is taken and its last observation altered, so each condition is tested on its own.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _gt_synthetic_plant import config, fly_session
from test_joint import AffinePlant, _fly

from groundtune.core.joint import locality_factors
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Stop,
    TunerState,
    decide,
)
from groundtune.errors import ScenarioError


def _support(state: TunerState, locality: float = 0.7) -> float:
    flown = [r.plan.gains for r in state.history]
    f = locality_factors(flown, flown[-1], config().max_step, locality)
    return float(np.sum(1.0 / f))


def _with_last_metrics(state: TunerState, values: np.ndarray) -> TunerState:
    last = state.history[-1]
    m = last.observation.metrics
    obs = replace(last.observation, metrics=MetricEstimate(m.names, values, m.cov))
    return TunerState(state.start_gains, state.history[:-1] + (ManeuverRecord(last.plan, obs),))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_flown_point_measured_outside_the_threshold_does_not_stop(seed: int) -> None:
    """Same joint model (theta untouched), the last maneuver's own zeta 3 % off: fly on."""
    state, stop = _fly(seed)
    assert isinstance(stop, Stop) and stop.converged
    cfg = config(strategy="model_based", max_maneuvers=25)
    assert isinstance(decide(cfg, state), Stop)
    values = np.array(state.history[-1].observation.metrics.values, dtype=float)
    values[0] = 0.7 * 1.03
    again = decide(cfg, _with_last_metrics(state, values))
    assert isinstance(again, ManeuverPlan)


def _fly_quiet(seed: int, **over: object) -> tuple[TunerState, Stop]:
    """A session on the affine plant with a hundredth of its noise variance: the joint band
    is inside as soon as the model exists, however far apart the maneuvers are."""
    cfg = config(**{"strategy": "model_based", "max_maneuvers": 25, **over})
    return fly_session(cfg, AffinePlant(seed, scale=0.01), limit=40)


LOCAL = 0.1  # a short affine range (max_step units): the maneuvers far from the stop count little


@pytest.mark.parametrize("seed", [1, 2])
def test_min_support_two_never_stops_on_one_maneuver_alone(seed: int) -> None:
    """With little noise and a short affine range the default rule stops on the first
    maneuver near the target, the others far away (support below 2); ``min_support = 2``
    flies on until a second one near it confirms."""
    state, stop = _fly_quiet(seed, locality=LOCAL)
    assert stop.converged and _support(state, LOCAL) < 2.0
    strict = config(strategy="model_based", max_maneuvers=25, min_support=2.0, locality=LOCAL)
    assert isinstance(decide(strict, state), ManeuverPlan)
    strict_state, strict_stop = _fly_quiet(seed, min_support=2.0, locality=LOCAL)
    assert strict_stop.converged and _support(strict_state, LOCAL) >= 2.0 - 1e-9
    assert len(strict_state.history) > len(state.history)


def test_min_support_must_be_positive() -> None:
    with pytest.raises(ScenarioError, match="min_support"):
        config(strategy="model_based", min_support=0.0)

