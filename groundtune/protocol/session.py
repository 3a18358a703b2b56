"""The Learn-to-Fly tuning session as a sans-I/O state machine: events in, commands out.

Rule 1: everything that decides what the session does next lives here or in the pure tuner
and safety modules it calls; the driver (``groundtune.session.app`` live, a tlog replay, the
in-process
simulator, a journal replay) only turns commands into I/O and I/O into events. Time is passed
in with every event (``t_s``, any monotonic clock the driver chooses; vehicle time is best).

Rule 2: the machine is deterministic: the same events give the same commands. That is what
lets a journal of the events resume or replay a session (``groundtune.session.journal``).

Theory of operation
-------------------
::

    IDLE --Start--> WRITING --all ParamConfirmed--> SETTLING --Tick >= wait--> EXCITING
    EXCITING --ManeuverWindowReady--> IDENTIFYING --EstimateReady--> (tuner decides)
        next maneuver: WRITING (or SETTLING when the gains are already on the vehicle)
        stop, converged: DONE (tuned gains kept)
        stop, not converged: REVERTING (unless keep) -> DONE
    estimate rejected or failed: fly the same maneuver again (at most ``max_rejects`` times;
        a perturbation whose loop could not be identified is flown again at half the size)
    LinkLost | OperatorAbort | Timeout | deadline | ParamFailed | ExcitationRefused |
        unsafe update: REVERTING (unless keep) --all confirmed--> ABORTED
    REVERTING --ParamFailed | deadline--> FAILED (pre-session gains NOT confirmed)
    Resume (after a restart, in any live state): re-fly the maneuver in progress
    Resume of an ABORTED session (link lost, Ctrl-C, timeout, ... after the pre-session gains
        were restored): the same, the maneuver in progress checked by safety again (an update
        refused as unsafe is refused again); DONE and FAILED sessions stay ended

Each state has a deadline; a :class:`Tick` past it is a timeout. Events that a state does not
expect (a duplicate PARAM_VALUE echo, a late window) are ignored. :class:`ParamConfirmed` means
"the parameter client confirmed a write of this value" (``protocol.params`` WriteConfirmed); one
whose value is not the value pending is the confirmation of an earlier write and is ignored; a
refused write arrives as :class:`ParamFailed` (``protocol.params`` OpFailed). In ``replay`` mode
nothing is ever written: :class:`ExpectGains` replaces :class:`WriteGains` and the gains count
as set.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any, Literal

from groundtune.core.safety import SafetyLimits, check_estimate, check_update
from groundtune.core.tuner import (
    Decision,
    ManeuverPlan,
    Observation,
    Stop,
    TunerConfig,
    TunerState,
    decide,
    record,
)
from groundtune.errors import DataError, IdentificationError, ReplayWriteRefused, ScenarioError

__all__ = [
    "State", "TERMINAL_STATES",
    "Start", "Resume", "ParamConfirmed", "ParamFailed", "Tick", "ExcitationRefused",
    "ManeuverWindowReady", "EstimateReady", "EstimateFailed", "LinkLost", "OperatorAbort",
    "Timeout", "Event", "EVENT_TYPES",
    "WriteGains", "RevertGains", "ExpectGains", "Wait", "StartExcitation", "Identify",
    "Decided", "Rejected", "Refused", "Finish", "Command", "COMMAND_TYPES",
    "ExcitationPlan", "SessionConfig", "Outcome", "Session",
]

Gains = tuple[tuple[str, float], ...]
Source = Literal["onboard", "gcs", "pilot"]


class State(Enum):
    """Session states."""

    IDLE = "idle"
    WRITING = "writing"
    SETTLING = "settling"
    EXCITING = "exciting"
    IDENTIFYING = "identifying"
    REVERTING = "reverting"
    DONE = "done"
    ABORTED = "aborted"
    FAILED = "failed"


TERMINAL_STATES = frozenset({State.DONE, State.ABORTED, State.FAILED})

# --- events ---------------------------------------------------------------------------------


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
    """Time passes (send at least at :meth:`Session.next_deadline`)."""

    t_s: float


@dataclass(frozen=True)
class ExcitationRefused:
    """The vehicle refused to start the onboard excitation (COMMAND_ACK denied)."""

    t_s: float
    reason: str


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
         | ManeuverWindowReady | EstimateReady | EstimateFailed | LinkLost | OperatorAbort
         | Timeout)
EVENT_TYPES: tuple[type, ...] = (
    Start, Resume, ParamConfirmed, ParamFailed, Tick, ExcitationRefused, ManeuverWindowReady,
    EstimateReady, EstimateFailed, LinkLost, OperatorAbort, Timeout)

# --- commands -------------------------------------------------------------------------------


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
    """

    shape: str
    amplitude_rad: float
    duration_s: float
    f_min_hz: float
    f_max_hz: float
    lead_s: float = 1.5
    tail_s: float = 1.5
    sign_pair_gap_s: float = 0.0

    @property
    def window_s(self) -> float:
        """Length of one maneuver's record [s] (both halves of a sign pair)."""
        played = (2.0 * self.duration_s + self.sign_pair_gap_s if self.sign_pair_gap_s > 0.0
                  else self.duration_s)
        return self.lead_s + played + self.tail_s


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
    """Identify the window of ``maneuver``; hold ``tau_s`` (None: estimate the delay)."""

    maneuver: int
    tau_s: float | None
    start_s: float
    end_s: float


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
    flight_s : seconds of maneuver data recorded (excitations x window length).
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

# --- configuration --------------------------------------------------------------------------


@dataclass(frozen=True)
class SessionConfig:
    """Everything the machine needs (built by ``groundtune.session.scenario``).

    Attributes
    ----------
    tuner, safety : strategy and limits. excitation, source : what to fly and who flies it.
    start_gains : gains of maneuver 1 (None: the vehicle's current gains).
    settle_s : wait after a confirmed write before exciting [s].
    write_timeout_s, identify_timeout_s, revert_timeout_s : state deadlines [s].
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


# --- the machine ----------------------------------------------------------------------------

_Handler = Callable[["Session", Any], list[Command]]


class Session:
    """The tuning session. Feed events with :meth:`handle`; execute the commands returned."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        self._state = State.IDLE
        self._tuner: TunerState | None = None
        self._backup: dict[str, float] = {}
        self._vehicle: dict[str, float] = {}
        self._plan: ManeuverPlan | None = None
        self._pending: dict[str, float] = {}
        self._deadline: float | None = None
        self._wait_until: float | None = None
        self._rejects = 0
        self._excitations = 0
        self._written = False
        self._end: tuple[State, bool, str, Stop | None] | None = None  # after the revert
        self._outcome: Outcome | None = None

    # -- inspection --
    @property
    def state(self) -> State:
        """Current state."""
        return self._state

    @property
    def tuner_state(self) -> TunerState | None:
        """The strategy's history (None before Start)."""
        return self._tuner

    @property
    def plan(self) -> ManeuverPlan | None:
        """The maneuver in progress."""
        return self._plan

    @property
    def outcome(self) -> Outcome | None:
        """The outcome once terminal."""
        return self._outcome

    @property
    def backup(self) -> Gains:
        """The pre-session gains."""
        return tuple(self._backup.items())

    def next_deadline(self) -> float | None:
        """The time by which the driver must send a :class:`Tick`."""
        times = [t for t in (self._wait_until, self._deadline) if t is not None]
        return min(times) if times else None

    # -- the one entry point --
    def handle(self, event: Event) -> list[Command]:
        """Process one event; return the commands to execute, in order."""
        if self._state in TERMINAL_STATES:
            if isinstance(event, Resume) and self._resumable():
                return self._on_resume_aborted(event)
            return []
        if isinstance(event, (LinkLost, OperatorAbort, Timeout)):
            return self._on_abort_event(event)
        if isinstance(event, Tick) and self._deadline is not None and event.t_s >= self._deadline:
            return self._on_deadline(event.t_s)
        handler = _TRANSITIONS[self._state].get(type(event))
        return [] if handler is None else handler(self, event)

    # -- handlers --
    def _on_start(self, ev: Start) -> list[Command]:
        names = self.config.tuner.gain_names
        got = dict(ev.vehicle_gains)
        missing = [n for n in names if n not in got]
        if missing:
            return self._terminal(State.ABORTED, False, f"vehicle lacks parameters {missing}",
                                  None, restored=True)
        self._backup = {n: float(got[n]) for n in names}
        self._vehicle = dict(self._backup)
        start = self.config.start_gains or tuple(self._backup[n] for n in names)
        self._tuner = TunerState(tuple(float(k) for k in start))
        return self._decide_and_go(ev.t_s)

    def _on_resume(self, ev: Resume) -> list[Command]:
        if self._state is State.IDLE:
            return self._on_start(Start(ev.t_s, ev.vehicle_gains))
        self._vehicle.update({n: float(v) for n, v in ev.vehicle_gains})
        self._rejects = 0
        if self._state is State.REVERTING:
            return self._revert(ev.t_s, "resumed while restoring the pre-session gains")
        assert self._plan is not None
        return self._begin(self._plan, ev.t_s, check=False)

    def _resumable(self) -> bool:
        return (self._state is State.ABORTED and self._plan is not None
                and self._tuner is not None and self.config.mode != "replay")

    def _on_resume_aborted(self, ev: Resume) -> list[Command]:
        assert self._plan is not None
        self._outcome, self._end = None, None
        self._vehicle.update({n: float(v) for n, v in ev.vehicle_gains})
        self._rejects = 0
        return self._begin(self._plan, ev.t_s, check=True)

    def _on_confirmed(self, ev: ParamConfirmed) -> list[Command]:
        if ev.name not in self._pending:
            return []
        if not _matches(ev.value, self._pending[ev.name], self.config.value_rtol):
            return []  # the confirmation of an earlier write (a refusal comes as ParamFailed)
        self._vehicle[ev.name] = float(ev.value)
        del self._pending[ev.name]
        if self._pending:
            return []
        if self._state is State.REVERTING:
            return self._after_revert()
        return self._settle(ev.t_s)

    def _on_write_failed(self, ev: ParamFailed) -> list[Command]:
        if ev.name not in self._pending:
            return []
        if self._state is State.REVERTING:
            return self._terminal(State.FAILED, False, f"could not restore {ev.name}: "
                                  f"{ev.reason}; pre-session gains NOT confirmed", None, False)
        return self._abort(ev.t_s, f"gain write failed: {ev.name}: {ev.reason}")

    def _on_settle_tick(self, ev: Tick) -> list[Command]:
        if self._wait_until is None or ev.t_s < self._wait_until:
            return []
        return self._excite(ev.t_s)

    def _on_window(self, ev: ManeuverWindowReady) -> list[Command]:
        if self._plan is None or ev.maneuver != self._plan.index:
            return []
        self._state = State.IDENTIFYING
        self._deadline = ev.t_s + self.config.identify_timeout_s
        return [Identify(ev.maneuver, self._plan.tau_s, ev.start_s, ev.end_s)]

    def _on_estimate(self, ev: EstimateReady) -> list[Command]:
        if self._plan is None or ev.maneuver != self._plan.index:
            return []
        missing = [n for n in self.config.tuner.metric_names
                   if n not in ev.observation.metrics.names]
        if missing:
            return self._reject(ev.t_s, (f"metrics {missing} not estimated",))
        verdict = check_estimate(self.config.safety, ev.observation)
        if not verdict.ok:
            return self._reject(ev.t_s, verdict.reasons)
        assert self._tuner is not None
        self._rejects = 0
        self._tuner = record(self._tuner, self._plan, ev.observation)
        return self._decide_and_go(ev.t_s)

    def _on_estimate_failed(self, ev: EstimateFailed) -> list[Command]:
        if self._plan is None or ev.maneuver != self._plan.index:
            return []
        return self._reject(ev.t_s, (f"identification failed: {ev.reason}",))

    def _on_excitation_refused(self, ev: ExcitationRefused) -> list[Command]:
        return self._abort(ev.t_s, f"excitation refused by the vehicle: {ev.reason}")

    def _on_abort_event(self, ev: LinkLost | OperatorAbort | Timeout) -> list[Command]:
        if isinstance(ev, LinkLost):
            cause = "link lost"
        elif isinstance(ev, OperatorAbort):
            cause = ev.reason
        else:
            cause = f"timeout: {ev.what}"
        if self._state is State.REVERTING:
            if isinstance(ev, Timeout):
                return self._revert_timed_out(cause)
            return []  # keep restoring; the driver retries the writes
        return self._abort(ev.t_s, cause)

    def _on_deadline(self, now: float) -> list[Command]:
        if self._state is State.REVERTING:
            return self._revert_timed_out("restore not confirmed in time")
        return self._abort(now, f"timeout in state {self._state.value}")

    # -- steps --
    def _decide_and_go(self, now: float) -> list[Command]:
        assert self._tuner is not None
        try:
            decision = decide(self.config.tuner, self._tuner)
        except (IdentificationError, DataError) as err:
            return self._abort(now, f"the tuner could not compute an update: {err}")
        head: list[Command] = [Decided(decision)]
        if isinstance(decision, Stop):
            return head + self._stop(now, decision)
        return head + self._begin(decision, now, check=True)

    def _begin(self, plan: ManeuverPlan, now: float, check: bool) -> list[Command]:
        self._plan = plan
        values = tuple(zip(self.config.tuner.gain_names, plan.gains, strict=True))
        if check:
            refused = self._safety_reasons(plan)
            if refused:
                return [Refused(plan.index, values, refused)] + self._abort(
                    now, "unsafe gain update refused: " + "; ".join(refused))
        if self.config.mode == "replay":
            self._vehicle.update(dict(values))
            return [ExpectGains(values, plan.index)] + self._settle(now)
        todo = {n: v for n, v in values if not _matches(self._vehicle.get(n, math.nan), v, 0.0)}
        if not todo:
            return self._settle(now)
        self._state = State.WRITING
        self._pending = dict(todo)
        self._written = True
        self._deadline = now + self.config.write_timeout_s
        return [self._write(WriteGains(tuple(todo.items()), plan.index))]

    def _safety_reasons(self, plan: ManeuverPlan) -> tuple[str, ...]:
        assert self._tuner is not None
        cfg = self.config
        base = next((r for r in reversed(self._tuner.history) if r.plan.gains == plan.reference
                     and r.plan.role != "perturbation"), None)
        obs = base.observation if base is not None else None
        verdict = check_update(
            cfg.safety, plan.reference, plan.gains, step_limited=plan.index > 0,
            model=None if obs is None else obs.model,
            model_gains=None if base is None else base.plan.gains,
            feedback=cfg.tuner.feedback,
            metrics=None if obs is None else obs.metrics.select(cfg.tuner.metric_names),
            sensitivity=None if plan.proposal is None else plan.proposal.sensitivity,
        )
        return verdict.reasons

    def _settle(self, now: float) -> list[Command]:
        self._state = State.SETTLING
        self._wait_until = now + self.config.settle_s
        self._deadline = None
        if self.config.settle_s <= 0.0:
            return self._excite(now)
        return [Wait(self._wait_until, "let the aircraft settle at the new gains")]

    def _excite(self, now: float) -> list[Command]:
        assert self._plan is not None
        cfg = self.config
        self._state = State.EXCITING
        self._wait_until = None
        allowed = (cfg.pilot_timeout_s if cfg.source == "pilot"
                   else cfg.excitation.window_s + cfg.window_margin_s)
        self._deadline = now + allowed
        self._excitations += 1
        p = self._plan
        return [StartExcitation(p.index, cfg.source, cfg.excitation, p.role, p.note,
                                self._rejects + 1)]

    def _reject(self, now: float, reasons: tuple[str, ...]) -> list[Command]:
        assert self._plan is not None
        self._rejects += 1
        plan = self._plan
        head: list[Command] = [Rejected(plan.index, reasons)]
        if self._rejects > self.config.max_rejects:
            return head + self._abort(now, f"maneuver {plan.index + 1}: "
                                      f"{self._rejects} estimates rejected ({reasons[0]})")
        if plan.role == "perturbation" and not any("excitation" in r for r in reasons):
            # the perturbed loop could not be identified: fly half the perturbation
            smaller = _halved(plan)
            return head + [Decided(smaller)] + self._begin(smaller, now, check=True)
        return head + self._settle(now)

    def _stop(self, now: float, stop: Stop) -> list[Command]:
        if stop.converged or self.config.keep or self.config.mode == "replay":
            return self._terminal(State.DONE, stop.converged, stop.message, stop,
                                  restored=False)
        self._end = (State.DONE, False, stop.message, stop)
        return self._revert(now, stop.message)

    def _abort(self, now: float, cause: str) -> list[Command]:
        if self.config.keep or self.config.mode == "replay" or not self._written:
            return self._terminal(State.ABORTED, False, cause, None,
                                  restored=not self._written)
        self._end = (State.ABORTED, False, cause, None)
        return self._revert(now, cause)

    def _revert(self, now: float, reason: str) -> list[Command]:
        self._state = State.REVERTING
        self._pending = dict(self._backup)
        self._wait_until = None
        self._deadline = now + self.config.revert_timeout_s
        return [self._write(RevertGains(tuple(self._backup.items()), reason))]

    def _after_revert(self) -> list[Command]:
        assert self._end is not None
        state, converged, reason, stop = self._end
        return self._terminal(state, converged, reason, stop, restored=True)

    def _revert_timed_out(self, cause: str) -> list[Command]:
        missing = ", ".join(sorted(self._pending))
        return self._terminal(State.FAILED, False, f"{cause}; {missing} not confirmed: "
                              "pre-session gains NOT restored", None, restored=False)

    def _terminal(self, state: State, converged: bool, reason: str, stop: Stop | None,
                  restored: bool) -> list[Command]:
        self._state = state
        self._deadline = self._wait_until = None
        self._pending = {}
        used = 0 if self._tuner is None else len(self._tuner.history)
        flight_s = self._excitations * self.config.excitation.window_s
        self._outcome = Outcome(state.value, converged, reason, restored,
                                tuple(self._vehicle.items()), stop, used, self._excitations,
                                flight_s)
        return [Finish(self._outcome)]

    def _write(self, cmd: WriteGains | RevertGains) -> WriteGains | RevertGains:
        if self.config.mode == "replay":
            raise ReplayWriteRefused(f"replay tried to write {cmd.values}")
        return cmd


def _halved(plan: ManeuverPlan) -> ManeuverPlan:
    i = plan.perturbed if plan.perturbed is not None else 0
    gains = list(plan.reference)
    gains[i] += 0.5 * plan.delta
    return replace(plan, gains=tuple(gains), delta=0.5 * plan.delta,
                   note=f"{plan.note}, halved after a rejected estimate")


def _matches(got: float, want: float, rtol: float) -> bool:
    return math.isfinite(got) and abs(got - want) <= rtol * abs(want) + 1e-7


_TRANSITIONS: dict[State, dict[type, _Handler]] = {
    State.IDLE: {Start: Session._on_start, Resume: Session._on_resume},
    State.WRITING: {ParamConfirmed: Session._on_confirmed, ParamFailed: Session._on_write_failed,
                    Resume: Session._on_resume},
    State.SETTLING: {Tick: Session._on_settle_tick, Resume: Session._on_resume},
    State.EXCITING: {ManeuverWindowReady: Session._on_window,
                     ExcitationRefused: Session._on_excitation_refused,
                     Resume: Session._on_resume},
    State.IDENTIFYING: {EstimateReady: Session._on_estimate,
                        EstimateFailed: Session._on_estimate_failed,
                        Resume: Session._on_resume},
    State.REVERTING: {ParamConfirmed: Session._on_confirmed,
                      ParamFailed: Session._on_write_failed, Resume: Session._on_resume},
}
