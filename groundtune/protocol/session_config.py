"""The configuration of a tuning session (``groundtune.protocol.session``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from groundtune.core.safety import SafetyLimits
from groundtune.core.tuner import TunerConfig
from groundtune.errors import ScenarioError
from groundtune.protocol.session_commands import ExcitationPlan, Source

__all__ = ["SessionConfig"]

@dataclass(frozen=True)
class SessionConfig:
    """Everything the machine needs (built by ``groundtune.session.scenario``).

    Attributes
    ----------
    tuner, safety : strategy and limits. excitation, source : what to fly and who flies it.
    start_gains : gains of maneuver 1 (None: the vehicle's current gains).
    settle_s : wait after a confirmed write before exciting [s].
    write_timeout_s, identify_timeout_s, revert_timeout_s : state deadlines [s].
    min_wall_s : ground-station wall time [s] that must also pass before any deadline expires,
        when the driver gives wall time (``Tick.wall_s``): vehicle time runs on while the ground
        station is stalled, and a deadline counted in it alone would expire for the ground
        station's own delay.
    window_margin_s : extra time allowed for a window beyond its length [s].
    pilot_timeout_s : time allowed for a pilot-flown maneuver [s].
    max_rejects : consecutive rejected estimates tolerated per maneuver.
    keep : keep the session's gains on abort instead of restoring.
    mode : ``live``, ``sim`` or ``replay`` (replay never writes).
    value_rtol : relative tolerance of an echo against the requested value.
    """

    tuner: TunerConfig
    safety: SafetyLimits
    excitation: ExcitationPlan
    source: Source = "onboard"
    start_gains: tuple[float, ...] | None = None
    settle_s: float = 1.0
    write_timeout_s: float = 20.0
    identify_timeout_s: float = 60.0
    revert_timeout_s: float = 20.0
    min_wall_s: float = 3.0
    window_margin_s: float = 10.0
    pilot_timeout_s: float = 120.0
    max_rejects: int = 2
    keep: bool = False
    mode: Literal["live", "sim", "replay"] = "live"
    value_rtol: float = 1e-4

    def __post_init__(self) -> None:
        if self.source not in ("onboard", "gcs", "pilot"):
            raise ScenarioError(f"excitation source {self.source!r}; valid: onboard, gcs, pilot")
        if self.mode not in ("live", "sim", "replay"):
            raise ScenarioError(f"session mode {self.mode!r}; valid: live, sim, replay")
        if self.tuner.gain_names != self.safety.gain_names:
            raise ScenarioError("tuner and safety limits name different gains")
