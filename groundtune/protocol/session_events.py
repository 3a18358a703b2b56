"""The events a tuning session (``groundtune.protocol.session``) takes in.

Each event carries the time it happened (``t_s``: vehicle time where the driver has it). The
machine is driven by nothing else, so the events of a journal rebuild the session exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

from groundtune.core.tuner import Observation

__all__ = [
    "Gains", "Start", "Resume", "ParamConfirmed", "ParamFailed", "Tick", "ExcitationRefused",
    "ExcitationStarted", "ManeuverWindowReady", "EstimateReady", "EstimateFailed", "LinkLost",
    "OperatorAbort", "Timeout", "Event", "EVENT_TYPES",
]

Gains = tuple[tuple[str, float], ...]

@dataclass(frozen=True)
class Start:
    """Begin; ``vehicle_gains`` are the pre-session values read from the vehicle (the backup)."""

    t_s: float
    vehicle_gains: Gains


@dataclass(frozen=True)
class Resume:
    """Continue after a restart; ``vehicle_gains`` are the values read now."""

    t_s: float
    vehicle_gains: Gains


@dataclass(frozen=True)
class ParamConfirmed:
    """A PARAM_VALUE echo matched a write (value as echoed)."""

    t_s: float
    name: str
    value: float


@dataclass(frozen=True)
class ParamFailed:
    """A write failed after all retries (timeout or rejected)."""

    t_s: float
    name: str
    reason: str


@dataclass(frozen=True)
class Tick:
    """Time passes (send at least at :meth:`Session.next_deadline`).

    ``wall_s`` is the ground station's own monotonic clock [s] when the driver has one (a live
    link): a deadline then also needs ``SessionConfig.min_wall_s`` of it to pass, so that a
    ground station that stalled while the vehicle flew on does not time itself out.
    """

    t_s: float
    wall_s: float | None = None


@dataclass(frozen=True)
class ExcitationRefused:
    """The vehicle refused to start the onboard excitation (COMMAND_ACK denied)."""

    t_s: float
    reason: str


@dataclass(frozen=True)
class ExcitationStarted:
    """The vehicle acknowledged the excitation of ``maneuver`` (COMMAND_ACK accepted, or its
    marker seen) at vehicle time ``t_s``: the maneuver's deadline counts from here."""

    t_s: float
    maneuver: int


@dataclass(frozen=True)
class ManeuverWindowReady:
    """The maneuver's data window is complete (vehicle time span)."""

    t_s: float
    maneuver: int
    start_s: float
    end_s: float


@dataclass(frozen=True)
class EstimateReady:
    """The identification of a maneuver finished."""

    t_s: float
    maneuver: int
    observation: Observation


@dataclass(frozen=True)
class EstimateFailed:
    """The identification of a maneuver raised (DataError, IdentificationError, ...)."""

    t_s: float
    maneuver: int
    reason: str


@dataclass(frozen=True)
class LinkLost:
    """No heartbeat within the link-loss timeout."""

    t_s: float


@dataclass(frozen=True)
class OperatorAbort:
    """The operator stopped the session (Ctrl-C, button)."""

    t_s: float
    reason: str = "operator abort"


@dataclass(frozen=True)
class Timeout:
    """A driver-side timeout (the machine also times out on its own deadlines)."""

    t_s: float
    what: str


Event = (Start | Resume | ParamConfirmed | ParamFailed | Tick | ExcitationRefused
         | ExcitationStarted | ManeuverWindowReady | EstimateReady | EstimateFailed | LinkLost
         | OperatorAbort | Timeout)
EVENT_TYPES: tuple[type, ...] = (
    Start, Resume, ParamConfirmed, ParamFailed, Tick, ExcitationRefused, ExcitationStarted,
    ManeuverWindowReady,
    EstimateReady, EstimateFailed, LinkLost, OperatorAbort, Timeout)
