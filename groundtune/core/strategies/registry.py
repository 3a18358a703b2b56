"""The strategy registry: name -> (config type, decide function).

The scenario names a strategy; :func:`strategy_config` builds its config from the scenario's
``[strategy]`` values (each config type takes the keys it declares and ignores the rest);
:func:`decide` dispatches on the type of ``config.strategy``. Adding a strategy is one module
with a config type and a ``decide`` and one entry in :data:`STRATEGIES`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from groundtune.core.strategies.configs import (
    ModelBasedConfig,
    PaperConfig,
    StatisticalConfig,
    StrategyConfig,
)
from groundtune.core.strategies.model_based import decide_model_based
from groundtune.core.strategies.paper import decide_paper
from groundtune.core.tuner_config import TunerConfig
from groundtune.core.tuner_types import Decision, TunerState
from groundtune.errors import ScenarioError

__all__ = ["Strategy", "STRATEGIES", "strategy_named", "strategy_config", "decide"]


@dataclass(frozen=True)
class Strategy:
    """One registered strategy."""

    name: str
    config_type: type[StrategyConfig]
    decide: Callable[[TunerConfig, TunerState], Decision]
    summary: str


#: The strategies, by name.
STRATEGIES: Mapping[str, Strategy] = {
    s.name: s for s in (
        Strategy("paper", PaperConfig, decide_paper,
                 "the paper: one-at-a-time perturbations, Gauss-Newton, threshold stop"),
        Strategy("statistical", StatisticalConfig, decide_paper,
                 "the paper's procedure, stopping on the +-band_sigma band"),
        Strategy("model_based", ModelBasedConfig, decide_model_based,
                 "a joint gain-parameterised LOES of all maneuvers, simultaneous perturbations"),
    )
}


def strategy_named(name: str) -> Strategy:
    """The registered strategy ``name``.

    Raises
    ------
    ScenarioError
        For an unknown name (the message lists the valid ones).
    """
    if name not in STRATEGIES:
        raise ScenarioError(f"strategy {name!r}; valid: {', '.join(STRATEGIES)}")
    return STRATEGIES[name]


def strategy_config(name: str, values: Mapping[str, Any]) -> StrategyConfig:
    """The config of strategy ``name`` from ``values`` (its own keys taken, others ignored)."""
    kind = strategy_named(name).config_type
    own = {f.name for f in dataclasses.fields(kind)}
    return kind(**{k: v for k, v in values.items() if k in own})


def decide(config: TunerConfig, state: TunerState) -> Decision:
    """The next maneuver or the stop, by the strategy ``config.strategy`` names."""
    name = config.strategy.name
    strategy = strategy_named(name)
    if type(config.strategy) is not strategy.config_type:
        raise ScenarioError(f"strategy {name!r} needs a {strategy.config_type.__name__}, got "
                            f"{type(config.strategy).__name__}")
    return strategy.decide(config, state)
