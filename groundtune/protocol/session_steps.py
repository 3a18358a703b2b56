"""The tuning session's state, deadlines and steps: what the machine does once it has decided.

:class:`SessionSteps` is the base of :class:`groundtune.protocol.session.Session`: it holds the
machine's data (state, the tuner's history, the backup and vehicle gains, pending writes,
deadlines), arms and checks the deadlines, and takes the steps the event handlers lead to --
decide, write the gains (or expect them in replay), settle, excite, reject, stop, abort, revert
and end with an :class:`~groundtune.protocol.session_commands.Outcome`. Which event leads to
which step (the transition table) lives in ``groundtune.protocol.session``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import Enum

from groundtune.core.safety import check_update
from groundtune.core.tuner import ManeuverPlan, Stop, TunerState, decide
from groundtune.errors import DataError, IdentificationError, ReplayWriteRefused
from groundtune.protocol.session_commands import (
    Command,
    Decided,
    ExpectGains,
    Finish,
    Outcome,
    Refused,
    Rejected,
    RevertGains,
    StartExcitation,
    Wait,
    WriteGains,
)
from groundtune.protocol.session_config import SessionConfig
from groundtune.protocol.session_events import Tick

__all__ = ["State", "TERMINAL_STATES", "SessionSteps"]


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


class SessionSteps:
    """The machine's data, deadlines and steps (the base of the session machine)."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        self._state = State.IDLE
        self._tuner: TunerState | None = None
        self._backup: dict[str, float] = {}
        self._vehicle: dict[str, float] = {}
        self._plan: ManeuverPlan | None = None
        self._pending: dict[str, float] = {}
        self._deadline: float | None = None
        self._deadline_wall: float | None = None  # the deadline's wall-clock part
        self._last_wall: float | None = None  # the newest Tick.wall_s seen
        self._wait_until: float | None = None
        self._rejects = 0
        self._excitations = 0
        self._flight_s = 0.0  # seconds of maneuver windows started (Outcome.flight_s)
        self._written = False
        self._end: tuple[State, bool, str, Stop | None] | None = None  # after the revert
        self._outcome: Outcome | None = None

    # -- deadlines --
    def _arm(self, until_s: float | None) -> None:
        """Set the state's deadline [vehicle s]; its wall-clock part counts from the newest
        wall clock seen (or from the next tick that has one)."""
        self._deadline = until_s
        self._deadline_wall = (None if self._last_wall is None
                               else self._last_wall + self.config.min_wall_s)

    def _deadline_passed(self, tick: Tick) -> bool:
        """Vehicle time is past the deadline and, when the tick has a wall clock, at least
        ``min_wall_s`` of it passed since the deadline was armed (a stalled ground station
        reading its backlog sees vehicle time leap, not progress missing)."""
        if tick.wall_s is not None:
            went_back = self._last_wall is not None and tick.wall_s < self._last_wall
            self._last_wall = tick.wall_s
            if self._deadline_wall is None or went_back:  # e.g. another process's clock
                self._deadline_wall = tick.wall_s + self.config.min_wall_s
        if self._deadline is None:
            return False
        if tick.t_s < self._deadline:
            return False
        return tick.wall_s is None or self._deadline_wall is None or \
            tick.wall_s >= self._deadline_wall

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
        self._arm(now + self.config.write_timeout_s)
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
            delay_s=self._tuner.tau_hold_s if self._tuner.tau_hold_s is not None
            else (None if obs is None else obs.tau_s),
        )
        return verdict.reasons

    def _settle(self, now: float) -> list[Command]:
        self._state = State.SETTLING
        self._wait_until = now + self.config.settle_s
        self._arm(None)
        if self.config.settle_s <= 0.0:
            return self._excite(now)
        return [Wait(self._wait_until, "let the aircraft settle at the new gains")]

    def _excite(self, now: float) -> list[Command]:
        assert self._plan is not None
        cfg = self.config
        self._state = State.EXCITING
        self._wait_until = None
        p = self._plan
        flown = cfg.excitation.for_maneuver(p.index)
        allowed = (cfg.pilot_timeout_s if cfg.source == "pilot"
                   else flown.window_s + cfg.window_margin_s)
        self._arm(now + allowed)
        self._excitations += 1
        self._flight_s += flown.window_s
        return [StartExcitation(p.index, cfg.source, flown, p.role, p.note,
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
        self._arm(now + self.config.revert_timeout_s)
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
        self._arm(None)
        self._wait_until = None
        self._pending = {}
        used = 0 if self._tuner is None else len(self._tuner.history)
        flight_s = self._flight_s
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
