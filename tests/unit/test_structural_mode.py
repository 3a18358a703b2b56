"""The model_based strategy's structural mode (issue 14): stop on the estimate pooled through
the delayed loop's structure, otherwise fly the placement on the latest model.

The synthetic world is the structure itself: every maneuver's closed loop is one open-loop
airframe plus the feedback, its metrics those of the delayed loop, so the structural change
between two gain sets is exact and only the noise (set per test) is not.
"""

from __future__ import annotations

import numpy as np
import pytest
from _gt_synthetic_plant import FEEDBACK, NAMES, config

from groundtune.core.delayed_placement import delayed_metrics
from groundtune.core.placement import LinearModel, feedback_row
from groundtune.core.structural_mode import structural_decision
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Stop,
    TunerState,
    decide,
)
from groundtune.core.tuner_types import Observation

TAU = 0.05
A_OL = np.array([[-8.0, 1.1], [-16.0, -3.6]])
B = np.array([0.2, -67.0])
NEAR_TARGET = (-0.12, 0.06)


def _model(gains: tuple[float, float]) -> LinearModel:
    return LinearModel(A_OL + np.outer(B, feedback_row(FEEDBACK, gains, 2)), B)


def _gamma(gains: tuple[float, float]) -> np.ndarray:
    return delayed_metrics(_model(gains), FEEDBACK, gains, gains, TAU)


TARGETS = tuple(float(x) for x in _gamma(NEAR_TARGET))


def _record(i: int, gains: tuple[float, float], rel_sd: float,
            shift: tuple[float, float] = (0.0, 0.0)) -> ManeuverRecord:
    g = _gamma(gains)
    values = g * (1.0 + np.asarray(shift))
    cov = np.diag((rel_sd * g) ** 2)
    obs = Observation(MetricEstimate(NAMES, values, cov), tau_s=TAU, model=_model(gains))
    role = "baseline" if i == 0 else "update"
    return ManeuverRecord(ManeuverPlan(i, role, gains, gains), obs)


def _state(*records: ManeuverRecord) -> TunerState:
    return TunerState((0.0, 0.0), tuple(records))


def _cfg(**over: object):  # type: ignore[no-untyped-def]
    return config(**{"strategy": "model_based", "targets": TARGETS, "structural_width": 0.2,
                     **over})


def _decide(state: TunerState, min_support: float = 1.5) -> object:
    return structural_decision(_cfg(), state, 0.2, min_support, 2.0, True)


def test_two_maneuvers_near_the_target_stop() -> None:
    """Each alone has a +-2 sigma band of 1.8 % (not inside with its 0.3 % offset); pooled,
    the band is 1.3 % and two maneuvers' worth support it."""
    near = (NEAR_TARGET[0] + 0.004, NEAR_TARGET[1] + 0.001)
    state = _state(_record(0, (0.0, 0.0), 0.009), _record(1, near, 0.009),
                   _record(2, NEAR_TARGET, 0.009, (0.003, -0.003)))
    stop = _decide(state)
    assert isinstance(stop, Stop) and stop.converged
    assert stop.metrics is not None and np.all(stop.metrics.sigma < 0.8 * 0.009
                                               * np.asarray(TARGETS))
    assert stop.gain_cov is not None and np.all(np.isfinite(stop.gain_cov))


def test_one_maneuver_near_the_target_does_not_stop() -> None:
    """The same latest maneuver with only the open loop before it (far: its move is not
    known well enough to count): support ~1, fly the placement on the latest model."""
    state = _state(_record(0, (0.0, 0.0), 0.009), _record(1, NEAR_TARGET, 0.009, (0.003, -0.003)))
    plan = _decide(state)
    assert isinstance(plan, ManeuverPlan) and "structural" in plan.note


def test_a_second_maneuver_that_disagrees_vetoes_the_stop() -> None:
    """The earlier maneuver reads zeta 1.5 % high (3.4 sigma) where the structure says it
    should not: their pool's band would be inside (zeta +0.7 % +- 0.45 %), the stop is vetoed."""
    near = (NEAR_TARGET[0] + 0.002, NEAR_TARGET[1] + 0.0005)
    agree = _state(_record(0, (0.0, 0.0), 0.003), _record(1, near, 0.003),
                   _record(2, NEAR_TARGET, 0.003))
    assert isinstance(_decide(agree), Stop)
    state = _state(_record(0, (0.0, 0.0), 0.003), _record(1, near, 0.003, (0.015, 0.0)),
                   _record(2, NEAR_TARGET, 0.003))
    assert isinstance(_decide(state), ManeuverPlan)


def test_the_latest_estimate_outside_the_threshold_does_not_stop() -> None:
    near = (NEAR_TARGET[0] + 0.004, NEAR_TARGET[1] + 0.001)
    state = _state(_record(0, (0.0, 0.0), 0.002), _record(1, near, 0.002),
                   _record(2, NEAR_TARGET, 0.002, (0.025, 0.0)))
    assert isinstance(_decide(state), ManeuverPlan)


def test_the_placement_from_afar_approaches_the_target() -> None:
    start = (-0.06, 0.05)
    state = _state(_record(0, (0.0, 0.0), 0.009), _record(1, start, 0.009))
    plan = _decide(state)
    assert isinstance(plan, ManeuverPlan) and plan.proposal is not None
    before = np.linalg.norm((np.subtract(start, NEAR_TARGET)) / np.array([0.3, 0.1]))
    after = np.linalg.norm((np.subtract(plan.gains, NEAR_TARGET)) / np.array([0.3, 0.1]))
    assert after < 0.5 * before


def test_the_budget_ends_it_unconverged() -> None:
    state = _state(_record(0, (0.0, 0.0), 0.009), _record(1, NEAR_TARGET, 0.009, (0.003, 0.0)))
    stop = structural_decision(_cfg(max_maneuvers=2), state, 0.2, 1.5, 2.0, True)
    assert isinstance(stop, Stop) and not stop.converged and stop.reason == "budget"


@pytest.mark.parametrize("width", [0.2, 0.0])
def test_decide_uses_the_mode_only_when_its_width_is_set(width: float) -> None:
    near = (NEAR_TARGET[0] + 0.004, NEAR_TARGET[1] + 0.001)
    state = _state(_record(0, (0.0, 0.0), 0.009), _record(1, near, 0.009),
                   _record(2, NEAR_TARGET, 0.009, (0.003, -0.003)))
    if width > 0.0:
        decision = decide(_cfg(structural_width=width), state)
        assert isinstance(decision, Stop) and decision.converged
    else:  # the joint design needs theta, which these records do not carry
        with pytest.raises(Exception, match="theta"):
            decide(_cfg(structural_width=width), state)
