"""The tuner's vocabulary: what a strategy reads and what it decides (pure data).

A strategy (:mod:`groundtune.core.strategies`) reads a :class:`TunerState` -- the start gains
and one :class:`ManeuverRecord` per completed maneuver (the :class:`ManeuverPlan` flown and the
:class:`Observation` identified from it) -- and returns a :class:`Decision`: the next
:class:`ManeuverPlan` or a :class:`Stop`. :func:`record` appends a completed maneuver. Every
type here is a frozen dataclass, journalled as it is (``groundtune.session.journal``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from groundtune.core.measured_reclose import MeasuredResponse
from groundtune.core.placement import LinearModel
from groundtune.errors import DataError

__all__ = [
    "Role",
    "StopReason",
    "MetricEstimate",
    "Observation",
    "observation_from_identification",
    "Sensitivity",
    "GainProposal",
    "ManeuverPlan",
    "ManeuverRecord",
    "TunerState",
    "Stop",
    "Decision",
    "record",
]

FloatArray = NDArray[np.float64]
Role = Literal["baseline", "perturbation", "update"]
StopReason = Literal["converged", "statistical", "budget", "placement_failed"]


@dataclass(frozen=True)
class MetricEstimate:
    """Metrics gamma with covariance R from one maneuver (or pooled).

    Attributes
    ----------
    names : metric names, e.g. ``("zeta", "omega_n_rad_s")``.
    values : (m,) values (SI: omega_n in rad/s).
    cov : (m, m) covariance R.
    """

    names: tuple[str, ...]
    values: FloatArray
    cov: FloatArray

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=np.float64).reshape(-1)
        c = np.asarray(self.cov, dtype=np.float64)
        if v.size != len(self.names) or c.shape != (v.size, v.size):
            raise DataError(
                f"metrics {self.names}: values {v.shape} and cov {c.shape} do not match")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "cov", c)

    @property
    def sigma(self) -> FloatArray:
        """(m,) standard deviations."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def select(self, names: Sequence[str]) -> MetricEstimate:
        """The sub-estimate for ``names``, in that order."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise DataError(f"metrics {missing} not estimated; available: {', '.join(self.names)}")
        idx = [self.names.index(n) for n in names]
        return MetricEstimate(tuple(names), self.values[idx], self.cov[np.ix_(idx, idx)])


@dataclass(frozen=True)
class Observation:
    """What the tuner needs from one identified maneuver.

    Attributes
    ----------
    metrics : gamma and R.
    tau_s, tau_se_s : equivalent delay and its standard error [s] (None if held/unknown).
    model : identified closed-loop model at the gains flown (for placement and safety).
    input_rms_rad : rms of the measured stick over the window [rad] (excitation check).
    theta, theta_cov : identified LOES parameters (6,) and their covariance (6, 6), in the
        order of ``groundtune.core.loes.THETA_NAMES`` (the ``model_based`` strategy's data).
    response : the identifier's measured closed-loop response at the gains flown (the
        frequency-response method's; None otherwise), for ``structural_prediction =
        "measured"`` (:mod:`groundtune.core.measured_reclose`).
    """

    metrics: MetricEstimate
    tau_s: float | None = None
    tau_se_s: float | None = None
    model: LinearModel | None = None
    input_rms_rad: float | None = None
    theta: FloatArray | None = None
    theta_cov: FloatArray | None = None
    response: MeasuredResponse | None = None


def observation_from_identification(ident: Any, input_rms_rad: float | None = None) -> Observation:
    """Build an :class:`Observation` from a ``groundtune.core.identify.Identification``.

    Duck-typed on the documented fields ``.metrics`` (names, values, cov), ``.delay`` (tau_s,
    se_s), ``.loes`` (a_matrix, b_matrix) and ``.measured`` (optional).
    """
    m = ident.metrics
    metrics = MetricEstimate(tuple(m.names), np.asarray(m.values), np.asarray(m.cov))
    delay = getattr(ident, "delay", None)
    loes = getattr(ident, "loes", None)
    model = None if loes is None else LinearModel(loes.a_matrix, loes.b_matrix)
    return Observation(
        metrics,
        tau_s=None if delay is None else float(delay.tau_s),
        tau_se_s=None if delay is None else float(delay.se_s),
        model=model,
        input_rms_rad=input_rms_rad,
        theta=None if loes is None else np.asarray(loes.theta, dtype=np.float64),
        theta_cov=None if loes is None else np.asarray(loes.cov, dtype=np.float64),
        response=getattr(ident, "measured", None),
    )


@dataclass(frozen=True)
class Sensitivity:
    """A finite-difference sensitivity matrix d gamma / d k.

    Attributes
    ----------
    matrix : (m, n) [metric units per gain unit].
    gains : (n,) gains it was measured around.
    deltas : (n,) perturbation used per gain (signed; central: the forward one).
    method : ``"backward"``, ``"central"`` or ``"predicted"``.
    """

    matrix: FloatArray
    gains: tuple[float, ...]
    deltas: tuple[float, ...]
    method: str


@dataclass(frozen=True)
class GainProposal:
    """A gain update and where it came from.

    Attributes
    ----------
    gains_from, gains_to : gains before and after the update.
    method : ``"gauss_newton"`` or ``"pole_placement"``.
    raw_step : unlimited step (Gauss-Newton M^-1 g, or placement - gains_from).
    step_scale : factor (<= 1) applied by the step limit.
    clipped : True when the bounds changed the result.
    cost : J(k) at gains_from (Eq. 8) (NaN for placement).
    nu : gamma_d - gamma at gains_from.
    gain_cov : (n, n) cov(k) = M^-1 (NaN for placement).
    sensitivity : the S used (None for placement).
    """

    gains_from: tuple[float, ...]
    gains_to: tuple[float, ...]
    method: str
    raw_step: tuple[float, ...]
    step_scale: float
    clipped: bool
    cost: float
    nu: tuple[float, ...]
    gain_cov: FloatArray
    sensitivity: Sensitivity | None = None

    @property
    def gain_sigma(self) -> FloatArray:
        """(n,) standard deviations of the gains from cov(k)."""
        return np.sqrt(np.clip(np.diag(self.gain_cov), 0.0, None))


@dataclass(frozen=True)
class ManeuverPlan:
    """The next maneuver to fly.

    Attributes
    ----------
    index : 0-based maneuver number in the session.
    role : ``baseline``, ``perturbation`` or ``update``.
    gains : gains to write before the maneuver.
    reference : gains of the baseline this maneuver relates to (step limits are from here).
    tau_s : delay to hold in the identification (None: estimate it).
    perturbed : index of the perturbed gain (perturbations only).
    delta : signed perturbation of that gain.
    note : human-readable purpose.
    proposal : the update that produced these gains (updates only).
    """

    index: int
    role: Role
    gains: tuple[float, ...]
    reference: tuple[float, ...]
    tau_s: float | None = None
    perturbed: int | None = None
    delta: float = 0.0
    note: str = ""
    proposal: GainProposal | None = None


@dataclass(frozen=True)
class ManeuverRecord:
    """One completed maneuver: the plan flown and what was identified."""

    plan: ManeuverPlan
    observation: Observation


@dataclass(frozen=True)
class TunerState:
    """Everything the strategy knows: the start gains and the completed maneuvers."""

    start_gains: tuple[float, ...]
    history: tuple[ManeuverRecord, ...] = field(default=())

    @property
    def tau_hold_s(self) -> float | None:
        """The delay estimated on maneuver 1 (None before it)."""
        return self.history[0].observation.tau_s if self.history else None


@dataclass(frozen=True)
class Stop:
    """The end of the procedure.

    Attributes
    ----------
    reason : ``converged`` (threshold rule), ``statistical``, ``budget`` or
        ``placement_failed``.
    converged : True when the stop rule was met.
    gains : the final gains (those of the last baseline/update).
    metrics : the (pooled) estimate at those gains.
    gain_cov : cov(k) = M^-1 of the last Gauss-Newton step (None if none was taken).
    message : human-readable explanation.
    probability_inside : P(true metrics within the thresholds) under the final estimate
        (``model_based`` only; None otherwise).
    """

    reason: StopReason
    converged: bool
    gains: tuple[float, ...]
    metrics: MetricEstimate | None
    gain_cov: FloatArray | None
    message: str
    probability_inside: float | None = None


Decision = ManeuverPlan | Stop


def record(state: TunerState, plan: ManeuverPlan, observation: Observation) -> TunerState:
    """Append a completed maneuver (pure)."""
    if plan.index != len(state.history):
        raise ValueError(f"maneuver {plan.index} recorded as number {len(state.history)}")
    return TunerState(state.start_gains, state.history + (ManeuverRecord(plan, observation),))

