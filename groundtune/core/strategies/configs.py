"""Each strategy's own settings, as frozen dataclasses validated on construction.

The problem shared by every strategy (gain names, bounds, targets, budget, feedback structure)
is :class:`groundtune.core.tuner_config.TunerConfig`; what only one strategy reads is here, in
the strategy's config type, named by the class attribute ``name`` (the registry key of
:mod:`groundtune.core.strategies.registry`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from groundtune.errors import ScenarioError

__all__ = ["StrategyConfig", "PaperConfig", "StatisticalConfig", "ModelBasedConfig"]


@dataclass(frozen=True)
class StrategyConfig:
    """Base of the strategy config types (``name``: the strategy's registry key)."""

    name: ClassVar[str] = ""


@dataclass(frozen=True)
class PaperConfig(StrategyConfig):
    """The paper's procedure (``groundtune.core.strategies.paper``).

    Attributes
    ----------
    perturbation_rel : backward perturbation as a fraction of the gain (0.10).
    floor_sigma : minimum signal-to-noise ratio of a finite difference (4).
    differences : ``"backward"`` (paper) or ``"central"``.
    sensitivity_update : after a Gauss-Newton update that did not converge, ``"perturb"``
        measures the sensitivity again around the new gains (the paper's procedure repeated);
        ``"broyden"`` corrects the last S by the rank-one (Broyden) update from the observed
        step and steps again at once; ``"reuse"`` steps again with the last S; both perturb
        again only if the weighted error grew.
    """

    name: ClassVar[str] = "paper"
    perturbation_rel: float = 0.10
    floor_sigma: float = 4.0
    differences: Literal["backward", "central"] = "backward"
    sensitivity_update: Literal["perturb", "broyden", "reuse"] = "perturb"

    @property
    def stop_band_sigma(self) -> float | None:
        """Half-width of the statistical stop band [sigma]; None: the threshold rule."""
        return None

    def __post_init__(self) -> None:
        if not (0.0 < self.perturbation_rel <= 1.0):
            raise ScenarioError(f"perturbation_rel {self.perturbation_rel!r} must be in (0, 1]")
        if not (0.0 <= self.floor_sigma < math.inf):
            raise ScenarioError(f"floor_sigma {self.floor_sigma!r} must be finite and >= 0")
        if self.differences not in ("backward", "central"):
            raise ScenarioError(f"differences {self.differences!r}; valid: backward, central")
        if self.sensitivity_update not in ("perturb", "broyden", "reuse"):
            raise ScenarioError(f"sensitivity_update {self.sensitivity_update!r}; valid: "
                                "perturb, broyden, reuse")


@dataclass(frozen=True)
class StatisticalConfig(PaperConfig):
    """The paper's procedure with the statistical stop: the +-``band_sigma`` band of the
    estimate pooled at the current gains inside the threshold (while the point estimate is
    inside but the band is not, the same gains are flown again to pool).

    Attributes
    ----------
    band_sigma : half-width of the stop band in standard deviations (2).
    """

    name: ClassVar[str] = "statistical"
    band_sigma: float = 2.0

    @property
    def stop_band_sigma(self) -> float | None:
        """Half-width of the statistical stop band [sigma]."""
        return self.band_sigma

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive("band_sigma", self.band_sigma)


@dataclass(frozen=True)
class ModelBasedConfig(StrategyConfig):
    """The joint-model strategy (``groundtune.core.strategies.model_based``).

    Attributes
    ----------
    metric_set : the identifier's metric set (``groundtune.core.metrics.METRIC_SETS``), the
        map theta -> gamma the joint model evaluates.
    band_sigma : half-width of the stop band in standard deviations (2).
    band_floor : relative one-sigma floor of every stop band (the joint design's and the
        structural mode's), a fraction of each metric's target: the band's sigma is
        sqrt(sigma^2 + (band_floor |target|)^2), a systematic error of the identifier that no
        pooling of maneuvers removes; must be below every metric's threshold and
        ``band_sigma`` times it too (else no band could ever be inside) (0: off).
    probe_scale : simultaneous perturbation length in max_step units (each gain at most its
        ``perturbation_max``) (0.5).
    lm_damping : initial Levenberg-Marquardt damping (Marquardt scaling) (0.01).
    scale_prior_dof : weight nu_0 (in degrees of freedom) of the reported covariances' scale
        in the joint fit's variance factor (``inf``: use the reported covariances as they are).
    locality : distance (in max_step units) at which the affine model's error is taken equal
        to a maneuver's noise (``inf``: a global affine model).
    trust_radius : largest Levenberg-Marquardt step length, in max_step units (0.7).
    min_support : the stop also needs this many maneuvers' worth of data at the flown gains,
        sum_i 1 / f_i over the joint fit's locality factors (1: the latest maneuver alone may
        stop; 2: a maneuver near it must confirm it) (1).
    placement_delay : which pole placements put the identified delay in the feedback path,
        anchored at the identified model (:mod:`groundtune.core.delayed_placement`):
        ``"none"`` (delay-free, the paper's), ``"approach"`` (the placements on the latest
        model before the joint model exists, maneuver 3 on; the first update stays the
        paper's), ``"all"`` (the first update too) (``"none"``).
    joint_weights : the covariance each maneuver's theta is weighted by in the joint fit:
        ``"own"`` (its own reported covariance) or ``"pooled"`` (the locality-weighted mean
        of all maneuvers' covariances, :func:`groundtune.core.joint_weights.pooled_covariances`:
        no weight depends on its own maneuver's noise, which the residual-based covariances
        in gusts correlate with the estimate) (``"own"``).
    joint_scale : the joint fit's variance factor: ``"theta"`` (one, over all parameters) or
        ``"metrics"`` (one per metric, on the residuals projected on its gradient,
        :func:`groundtune.core.joint_weights.with_metric_scales`) (``"theta"``).
    joint_serial : the metric bands under serially correlated maneuver errors: ``"none"``
        (independent maneuvers) or ``"hac"`` (each metric's variance multiplied by the
        Newey-West long-run over the plain variance of its standardized residuals in flight
        order, floored at 1, :mod:`groundtune.core.joint_serial`) (``"none"``).
    joint_serial_lags : the lags L of ``"hac"``'s Bartlett kernel (4).
    structural_width : relative error of the loop structure's predicted change of the metrics
        between gain sets; finite: the structural mode (:mod:`groundtune.core.structural_mode`:
        stop on the estimate pooled through the structure, fly pole placements on the latest
        model) (0: off, the joint design).
    structural_min_support : the structural stop needs this many maneuvers' worth of data in
        the pool at the flown gains (1.5).
    structural_prediction : how the structural mode predicts the metrics' change between gain
        sets, in its pool and its placements: ``"poles"`` (the delayed loop's two slowest poles
        on the latest LOES, :mod:`groundtune.core.delayed_placement`) or ``"measured"`` (the
        latest maneuver's measured response re-closed at the other gains and ES-matched,
        :mod:`groundtune.core.measured_reclose`; ``"poles"`` where the maneuver has no
        measured response) (``"poles"``).
    """

    name: ClassVar[str] = "model_based"
    metric_set: str = "zeta_wn"
    band_sigma: float = 2.0
    band_floor: float = 0.0
    probe_scale: float = 0.5
    lm_damping: float = 1e-2
    scale_prior_dof: float = 2.0
    locality: float = 0.7
    trust_radius: float = 0.7
    min_support: float = 1.0
    placement_delay: Literal["none", "approach", "all"] = "none"
    joint_weights: Literal["own", "pooled"] = "own"
    joint_scale: Literal["theta", "metrics"] = "theta"
    joint_serial: Literal["none", "hac"] = "none"
    joint_serial_lags: int = 4
    structural_width: float = 0.0
    structural_min_support: float = 1.5
    structural_prediction: Literal["poles", "measured"] = "poles"

    def __post_init__(self) -> None:
        if not (self.structural_width >= 0.0 and self.structural_min_support >= 1.0):
            raise ScenarioError(f"structural_width must be >= 0 (0: off) and "
                                f"structural_min_support >= 1, got {self.structural_width!r}, "
                                f"{self.structural_min_support!r}")
        for name in ("band_sigma", "probe_scale", "lm_damping", "trust_radius", "min_support"):
            _positive(name, getattr(self, name))
        if not self.locality > 0.0:
            raise ScenarioError(f"locality must be > 0 (inf allowed), got {self.locality!r}")
        if self.placement_delay not in ("none", "approach", "all"):
            raise ScenarioError(f"placement_delay {self.placement_delay!r}; valid: none, "
                                "approach, all")
        if self.structural_prediction not in ("poles", "measured"):
            raise ScenarioError(f"structural_prediction {self.structural_prediction!r}; valid: "
                                "poles, measured")
        if self.joint_weights not in ("own", "pooled"):
            raise ScenarioError(f"joint_weights {self.joint_weights!r}; valid: own, pooled")
        if self.joint_scale not in ("theta", "metrics"):
            raise ScenarioError(f"joint_scale {self.joint_scale!r}; valid: theta, metrics")
        if self.joint_serial not in ("none", "hac") or not self.joint_serial_lags >= 1:
            raise ScenarioError(f"joint_serial {self.joint_serial!r} (valid: none, hac), "
                                f"joint_serial_lags {self.joint_serial_lags!r} (>= 1)")
        if not (self.band_floor >= 0.0 and math.isfinite(self.band_floor)):
            raise ScenarioError(f"band_floor must be finite and >= 0 (0: off), got "
                                f"{self.band_floor!r}")
        if not self.scale_prior_dof >= 0.0:
            raise ScenarioError(f"scale_prior_dof must be >= 0 (inf allowed), got "
                                f"{self.scale_prior_dof!r}")


def _positive(name: str, value: float) -> None:
    if not (value > 0.0 and math.isfinite(value)):
        raise ScenarioError(f"{name} must be finite and > 0, got {value!r}")
