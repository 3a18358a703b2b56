"""The Learn-to-Fly tuning session as a sans-I/O state machine: events in, commands out.

Rule 1: everything that decides what the session does next lives here (with its steps in
``session_steps``) or in the pure tuner and safety modules it calls; the driver
(``groundtune.session.live_driver`` live, a tlog replay, the in-process simulator, a journal
replay) only turns commands into I/O and I/O into events. Time is passed in with every event
(``t_s``, any monotonic clock the driver chooses; vehicle time is best).

Rule 2: the machine is deterministic: the same events give the same commands. That is what
lets a journal of the events resume or replay a session (``groundtune.session.journal``).

Theory of operation
-------------------
::

    IDLE --Start--> WRITING --all ParamConfirmed--> SETTLING --Tick >= wait--> EXCITING
    EXCITING --ExcitationStarted--> EXCITING (the deadline now counts from the vehicle's ack)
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

Each state has a deadline; a :class:`Tick` past it is a timeout. Deadlines survive stalls of the
ground station: the maneuver's deadline counts from the vehicle's acknowledgement of the
excitation (:class:`ExcitationStarted`), not from when the command was sent, and when ticks carry
the ground station's wall clock a deadline also needs ``min_wall_s`` of it, so that a ground
station that was stalled (or is still reading a backlog of telemetry) while the vehicle flew on
does not time itself out.

The events, commands and configuration live in ``session_events``, ``session_commands`` and
``session_config``, the states and the steps the handlers here lead to in ``session_steps``;
this module re-exports them, so ``from groundtune.protocol import session`` gives the whole
vocabulary. Events that a state does not
expect (a duplicate PARAM_VALUE echo, a late window) are ignored. :class:`ParamConfirmed` means
"the parameter client confirmed a write of this value" (``protocol.params`` WriteConfirmed); one
whose value is not the value pending is the confirmation of an earlier write and is ignored; a
refused write arrives as :class:`ParamFailed` (``protocol.params`` OpFailed). In ``replay`` mode
nothing is ever written: :class:`ExpectGains` replaces :class:`WriteGains` and the gains count
as set.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from groundtune.core.safety import check_estimate
from groundtune.core.tuner import ManeuverPlan, TunerState, record
from groundtune.protocol.session_commands import (
    COMMAND_TYPES,
    Command,
    Decided,
    ExcitationPlan,
    ExpectGains,
    Finish,
    Identify,
    Outcome,
    Refused,
    Rejected,
    RevertGains,
    Source,
    StartExcitation,
    Wait,
    WriteGains,
)
from groundtune.protocol.session_config import SessionConfig
from groundtune.protocol.session_events import (
    EVENT_TYPES,
    EstimateFailed,
    EstimateReady,
    Event,
    ExcitationRefused,
    ExcitationStarted,
    Gains,
    LinkLost,
    ManeuverWindowReady,
    OperatorAbort,
    ParamConfirmed,
    ParamFailed,
    Resume,
    Start,
    Tick,
    Timeout,
)
from groundtune.protocol.session_steps import TERMINAL_STATES, SessionSteps, State, _matches

__all__ = [
    "State", "TERMINAL_STATES",
    "Start", "Resume", "ParamConfirmed", "ParamFailed", "Tick", "ExcitationRefused",
    "ExcitationStarted", "ManeuverWindowReady", "EstimateReady", "EstimateFailed", "LinkLost",
    "OperatorAbort", "Timeout", "Event", "EVENT_TYPES",
    "WriteGains", "RevertGains", "ExpectGains", "Wait", "StartExcitation", "Identify",
    "Decided", "Rejected", "Refused", "Finish", "Command", "COMMAND_TYPES",
    "ExcitationPlan", "SessionConfig", "Outcome", "Session", "Gains", "Source",
]


# --- the machine ----------------------------------------------------------------------------

_Handler = Callable[["Session", Any], list[Command]]


class Session(SessionSteps):
    """The tuning session. Feed events with :meth:`handle`; execute the commands returned."""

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
        if isinstance(event, Tick) and self._deadline_passed(event):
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

    def _on_excitation_started(self, ev: ExcitationStarted) -> list[Command]:
        """The vehicle runs the maneuver: its deadline counts from the acknowledgement."""
        cfg = self.config
        if self._plan is None or ev.maneuver != self._plan.index or cfg.source == "pilot":
            return []
        self._arm(ev.t_s + cfg.excitation.for_maneuver(ev.maneuver).window_s
                  + cfg.window_margin_s)
        return []

    def _on_window(self, ev: ManeuverWindowReady) -> list[Command]:
        if self._plan is None or ev.maneuver != self._plan.index:
            return []
        self._state = State.IDENTIFYING
        self._arm(ev.t_s + self.config.identify_timeout_s)
        flown = self.config.excitation.for_maneuver(ev.maneuver)
        # None when it is the session's own plan (every maneuver alike: journals as before)
        return [Identify(ev.maneuver, self._plan.tau_s, ev.start_s, ev.end_s,
                         None if flown == self.config.excitation else flown)]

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


_TRANSITIONS: dict[State, dict[type, _Handler]] = {
    State.IDLE: {Start: Session._on_start, Resume: Session._on_resume},
    State.WRITING: {ParamConfirmed: Session._on_confirmed, ParamFailed: Session._on_write_failed,
                    Resume: Session._on_resume},
    State.SETTLING: {Tick: Session._on_settle_tick, Resume: Session._on_resume},
    State.EXCITING: {ManeuverWindowReady: Session._on_window,
                     ExcitationRefused: Session._on_excitation_refused,
                     ExcitationStarted: Session._on_excitation_started,
                     Resume: Session._on_resume},
    State.IDENTIFYING: {EstimateReady: Session._on_estimate,
                        EstimateFailed: Session._on_estimate_failed,
                        Resume: Session._on_resume},
    State.REVERTING: {ParamConfirmed: Session._on_confirmed,
                      ParamFailed: Session._on_write_failed, Resume: Session._on_resume},
}
