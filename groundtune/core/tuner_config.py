"""The tuning problem as data: gains, bounds, targets, budget -- and the strategy's own config.

:class:`TunerConfig` holds what every strategy reads (per-gain tuples in ``gain_names`` order,
per-metric tuples in ``metric_names`` order); ``strategy`` is the strategy's own settings
(:mod:`groundtune.core.strategies.configs`), whose type names the strategy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from groundtune.core.placement import FeedbackTerm
from groundtune.core.strategies.configs import ModelBasedConfig, PaperConfig, StrategyConfig
from groundtune.core.tuner_types import TunerState
from groundtune.errors import ScenarioError

__all__ = ["TunerConfig"]


@dataclass(frozen=True)
class TunerConfig:
    """The tuning problem and the strategy (all per-gain tuples in ``gain_names`` order).

    Attributes
    ----------
    gain_names : vehicle parameter names of the tuned gains.
    metric_names : metric names; targets and thresholds in the same order.
    targets : desired metric values gamma_d.
    thresholds : relative tolerance per metric (0.02 = 2 %).
    lower, upper : absolute gain bounds; max_step : largest change per update, per gain.
    perturbation_floor : absolute minimum perturbation per gain.
    perturbation_max : absolute maximum perturbation per gain (default: ``max_step``); caps
        the floor, which is sized from a possibly poor sensitivity guess.
    first_update : ``"pole_placement"`` or ``"none"`` (go straight to perturbations).
    hold_tau : estimate tau on maneuver 1 only and hold it afterwards (paper).
    max_maneuvers : budget, including maneuver 1.
    feedback : how each gain enters the loop (data from the scenario), or None.
    strategy : the strategy's own config; its type names the strategy (``strategy.name``).
    """

    gain_names: tuple[str, ...]
    metric_names: tuple[str, ...]
    targets: tuple[float, ...]
    thresholds: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    max_step: tuple[float, ...]
    perturbation_floor: tuple[float, ...] = ()
    perturbation_max: tuple[float, ...] = ()
    first_update: Literal["pole_placement", "none"] = "pole_placement"
    hold_tau: bool = True
    max_maneuvers: int = 12
    feedback: tuple[FeedbackTerm, ...] | None = None
    strategy: StrategyConfig = PaperConfig()

    def tau_hold(self, state: TunerState) -> float | None:
        """The delay to hold in the next identification (None: estimate it)."""
        return state.tau_hold_s if self.hold_tau else None

    def __post_init__(self) -> None:
        n, m = len(self.gain_names), len(self.metric_names)
        if not self.perturbation_floor:
            object.__setattr__(self, "perturbation_floor", (0.0,) * n)
        if not self.perturbation_max:
            object.__setattr__(self, "perturbation_max", tuple(self.max_step))
        per_gain = ("lower", "upper", "max_step", "perturbation_floor", "perturbation_max")
        per_metric = ("targets", "thresholds")
        for name, size in [(f, n) for f in per_gain] + [(f, m) for f in per_metric]:
            if len(getattr(self, name)) != size:
                raise ScenarioError(f"TunerConfig.{name} needs {size} values, got "
                                    f"{len(getattr(self, name))}")
        if n == 0 or m == 0:
            raise ScenarioError("need at least one gain and one metric")
        if self.feedback is not None and len(self.feedback) != n:
            raise ScenarioError(f"feedback needs one term per gain ({n}), got {len(self.feedback)}")
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ScenarioError(f"gain bounds need lower < upper: {self.lower} / {self.upper}")
        if self.first_update not in ("pole_placement", "none"):
            raise ScenarioError(f"first_update {self.first_update!r}; valid: pole_placement, none")
        if not isinstance(self.strategy, StrategyConfig) or not self.strategy.name:
            raise ScenarioError(f"TunerConfig.strategy must be a strategy config "
                                f"(groundtune.core.strategies.configs), got {self.strategy!r}")
        if isinstance(self.strategy, ModelBasedConfig) and self.strategy.band_floor > 0.0:
            _check_band_floor(self.strategy, self.metric_names, self.thresholds)


def _check_band_floor(mb: ModelBasedConfig, names: tuple[str, ...],
                      thresholds: tuple[float, ...]) -> None:
    """A band floor at or above a metric's threshold (or band_sigma times it at or above) would
    keep that metric's stop band outside the threshold whatever the data: refused."""
    for name, thr in zip(names, thresholds, strict=True):
        if mb.band_floor >= thr or mb.band_sigma * mb.band_floor >= thr:
            raise ScenarioError(
                f"[strategy] band_floor = {mb.band_floor!r} must be below the threshold of "
                f"metric {name!r} ({thr!r}), band_sigma times it too (band_sigma = "
                f"{mb.band_sigma!r}: {mb.band_sigma * mb.band_floor:g}); else its stop band "
                "is never inside")
