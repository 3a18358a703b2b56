"""The commands a tuning session (``groundtune.protocol.session``) gives its driver, and its
outcome.

A driver executes each command in order (write and verify gains, start an excitation, identify a
window, wait) and reports back with events (``groundtune.protocol.session_events``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from groundtune.core.tuner import Decision, Stop
from groundtune.errors import ScenarioError
from groundtune.protocol.session_events import Gains

__all__ = [
    "Source", "WriteGains", "RevertGains", "ExpectGains", "Wait", "ExcitationPlan",
    "StartExcitation", "Identify", "Decided", "Rejected", "Refused", "Outcome", "Finish",
    "Command", "COMMAND_TYPES",
]

Source = Literal["onboard", "gcs", "pilot"]

@dataclass(frozen=True)
class WriteGains:
    """Write these gains (PARAM_SET each, verify by echo) for ``maneuver``."""

    values: Gains
    maneuver: int


@dataclass(frozen=True)
class RevertGains:
    """Write the pre-session gains back (verify by echo)."""

    values: Gains
    reason: str


@dataclass(frozen=True)
class ExpectGains:
    """Replay only: the session would write these gains now; nothing is written."""

    values: Gains
    maneuver: int


@dataclass(frozen=True)
class Wait:
    """Nothing to do until ``until_s`` (send a Tick then)."""

    until_s: float
    reason: str


@dataclass(frozen=True)
class ExcitationPlan:
    """What to play and how long to record around it.

    Attributes
    ----------
    shape, amplitude_rad, duration_s, f_min_hz, f_max_hz : as ``core.excitation.ExcitationSpec``.
    lead_s, tail_s : recording before and after the excitation [s].
    sign_pair_gap_s : as ``ExcitationSpec``: > 0 plays ``u``, the gap, ``-u`` (one maneuver).
    sign_pair_from : the first maneuver (1-based) flown as a sign pair when
        ``sign_pair_gap_s > 0``; the maneuvers before it play ``u`` once (:meth:`for_maneuver`).
    preroll_s : a multisine flown once (no sign pair) plays the period's last ``preroll_s``
        before its period (``ExcitationSpec.preroll_s``; after the quiet ``lead_s``) and is
        identified on exactly the period (:attr:`period_s`); a sign pair plays none
        (:attr:`spec_preroll_s`). 0: off.
    preroll_lead_s, preroll_tail_s : the quiet lead and the tail [s] of a maneuver that plays
        a pre-roll (None: ``lead_s``, ``tail_s``), so that the pre-roll can take the place of
        part of the lead and the tail (the period's response needs neither) and the maneuver
        keeps its length; :meth:`for_maneuver` resolves them into ``lead_s`` and ``tail_s``.
    """

    shape: str
    amplitude_rad: float
    duration_s: float
    f_min_hz: float
    f_max_hz: float
    lead_s: float = 1.5
    tail_s: float = 1.5
    sign_pair_gap_s: float = 0.0
    sign_pair_from: int = 1
    preroll_s: float = 0.0
    preroll_lead_s: float | None = None
    preroll_tail_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.preroll_s) and 0.0 <= self.preroll_s <= self.duration_s):
            raise ScenarioError(f"preroll_s must be in [0, duration_s] s, got {self.preroll_s!r}")
        for name in ("preroll_lead_s", "preroll_tail_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ScenarioError(f"{name} must be None or a finite time >= 0 s, "
                                    f"got {value!r}")
        if isinstance(self.sign_pair_from, bool) or not isinstance(self.sign_pair_from, int) \
                or self.sign_pair_from < 1:
            raise ScenarioError(f"sign_pair_from must be an integer >= 1 (a maneuver number), "
                                f"got {self.sign_pair_from!r}")

    @property
    def sign_pair(self) -> bool:
        """This plan plays ``u``, the gap, ``-u``."""
        return self.sign_pair_gap_s > 0.0

    @property
    def sign_pair_s(self) -> tuple[float, float, float] | None:
        """``(excitation start in the record, half T, gap)`` [s] of the pair
        (``IdentifyOptions.sign_pair_s``); None for one signal."""
        return (self.lead_s, self.duration_s, self.sign_pair_gap_s) if self.sign_pair else None

    @property
    def spec_preroll_s(self) -> float:
        """The ``ExcitationSpec.preroll_s`` this plan plays: ``preroll_s`` for a multisine
        flown once, 0 for a sign pair or another shape (resolve per maneuver with
        :meth:`for_maneuver` first)."""
        return self.preroll_s if self.shape == "multisine" and not self.sign_pair else 0.0

    @property
    def period_s(self) -> tuple[float, float] | None:
        """``(the analysed period's start in the record, T)`` [s] of a pre-rolled multisine
        (``IdentifyOptions.period_s``); None otherwise."""
        pre = self.spec_preroll_s
        return (self.lead_s + pre, self.duration_s) if pre > 0.0 else None

    @property
    def period_lines_hz(self) -> tuple[float, ...] | None:
        """The pre-rolled multisine's lines [Hz], DFT bins of its period
        (``IdentifyOptions.excited_hz``); None without a pre-roll."""
        if self.period_s is None:
            return None
        from groundtune.core.excitation import ExcitationSpec, multisine_frequencies

        return tuple(float(f) for f in multisine_frequencies(ExcitationSpec(
            "multisine", self.amplitude_rad, self.duration_s, self.f_min_hz, self.f_max_hz)))

    def for_maneuver(self, index: int) -> ExcitationPlan:
        """The plan maneuver ``index`` (0-based) flies: one signal (no gap) before
        ``sign_pair_from``, else this plan; a pre-rolled one with ``preroll_lead_s`` and
        ``preroll_tail_s`` as its ``lead_s`` and ``tail_s``. The result's ``sign_pair_from``
        is 1 and its ``preroll_lead_s`` and ``preroll_tail_s`` None (it is what is flown, as
        it stands)."""
        gap = 0.0 if index + 1 < self.sign_pair_from else self.sign_pair_gap_s
        flown = replace(self, sign_pair_gap_s=gap, sign_pair_from=1)
        if self.preroll_lead_s is None and self.preroll_tail_s is None:
            return flown
        pre = flown.spec_preroll_s > 0.0
        return replace(flown, preroll_lead_s=None, preroll_tail_s=None,
                       lead_s=_pick(pre, self.preroll_lead_s, self.lead_s),
                       tail_s=_pick(pre, self.preroll_tail_s, self.tail_s))

    @property
    def window_s(self) -> float:
        """Length of one maneuver's record [s] (both halves of a sign pair)."""
        played = (2.0 * self.duration_s + self.sign_pair_gap_s if self.sign_pair_gap_s > 0.0
                  else self.spec_preroll_s + self.duration_s)
        return self.lead_s + played + self.tail_s


def _pick(pre_rolled: bool, preroll_value: float | None, value: float) -> float:
    return preroll_value if pre_rolled and preroll_value is not None else value


@dataclass(frozen=True)
class StartExcitation:
    """Start maneuver ``maneuver``: onboard command, ground-streamed stick, or pilot prompt."""

    maneuver: int
    source: Source
    excitation: ExcitationPlan
    role: str
    note: str
    attempt: int


@dataclass(frozen=True)
class Identify:
    """Identify the window of ``maneuver``; hold ``tau_s`` (None: estimate the delay).

    ``excitation`` is what the maneuver flew (``ExcitationPlan.for_maneuver``: one signal or a
    sign pair, which the identification must know to cut the record); None: the session's.
    """

    maneuver: int
    tau_s: float | None
    start_s: float
    end_s: float
    excitation: ExcitationPlan | None = None


@dataclass(frozen=True)
class Decided:
    """The tuner's decision (for the journal and the operator)."""

    decision: Decision


@dataclass(frozen=True)
class Rejected:
    """An estimate was not used; the maneuver will be flown again if attempts remain."""

    maneuver: int
    reasons: tuple[str, ...]


@dataclass(frozen=True)
class Refused:
    """Safety refused a gain write; nothing was written."""

    maneuver: int
    gains: Gains
    reasons: tuple[str, ...]


@dataclass(frozen=True)
class Outcome:
    """How the session ended.

    Attributes
    ----------
    state : terminal state name (``done``, ``aborted``, ``failed``).
    converged : the stop rule was met.
    reason : why it ended.
    restored : the pre-session gains were written back and confirmed.
    vehicle_gains : gains on the vehicle at the end, as last confirmed.
    stop : the tuner's stop decision (None when interrupted).
    maneuvers_used : maneuvers identified and used; excitations : maneuvers started.
    flight_s : seconds of maneuver data recorded (the windows of the excitations started).
    """

    state: str
    converged: bool
    reason: str
    restored: bool
    vehicle_gains: Gains
    stop: Stop | None
    maneuvers_used: int
    excitations: int
    flight_s: float


@dataclass(frozen=True)
class Finish:
    """The session is over."""

    outcome: Outcome


Command = (WriteGains | RevertGains | ExpectGains | Wait | StartExcitation | Identify | Decided
           | Rejected | Refused | Finish)
COMMAND_TYPES: tuple[type, ...] = (WriteGains, RevertGains, ExpectGains, Wait, StartExcitation,
                                   Identify, Decided, Rejected, Refused, Finish)
