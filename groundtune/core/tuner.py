"""The tuner's public face: what a session needs to ask a strategy what to fly next.

The pieces live by role:

==========================================  ================================================
module                                      role
==========================================  ================================================
:mod:`groundtune.core.tuner_types`          the vocabulary: estimates, plans, history, stop
:mod:`groundtune.core.tuner_config`         the problem: gains, bounds, targets, budget
:mod:`groundtune.core.tuner_steps`          Gauss-Newton, finite differences, placement
:mod:`groundtune.core.strategies`           one module per strategy, its own config type,
                                            the registry (:mod:`.strategies.registry`)
:mod:`groundtune.core.joint`                the joint model of the ``model_based`` strategy
==========================================  ================================================

``decide(config, state) -> ManeuverPlan | Stop`` is computed from the history alone, so
every decision is reproducible from the record of observations (journal resume and replay);
``record(state, plan, observation)`` appends one completed maneuver.
"""

from __future__ import annotations

from groundtune.core.strategies.configs import (
    ModelBasedConfig,
    PaperConfig,
    StatisticalConfig,
    StrategyConfig,
)
from groundtune.core.strategies.registry import STRATEGIES, decide, strategy_config
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_types import (
    Decision,
    GainProposal,
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Observation,
    Role,
    Sensitivity,
    Stop,
    TunerState,
    observation_from_identification,
    record,
)

__all__ = [
    "Role", "MetricEstimate", "Observation", "observation_from_identification", "Sensitivity",
    "GainProposal", "ManeuverPlan", "ManeuverRecord", "TunerState", "Stop", "Decision",
    "record", "TunerConfig", "StrategyConfig", "PaperConfig", "StatisticalConfig",
    "ModelBasedConfig", "STRATEGIES", "strategy_config", "decide",
]
