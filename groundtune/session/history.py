"""What a journal says about a session's maneuvers, for the report and the replay.

The accepted maneuvers (plan flown and observation), the stop and the outcome are those of the
session machine rebuilt from the journal's events (:func:`groundtune.session.journal.
rebuild_session`): the same machine that flew the session decides again what was accepted, so
nothing here re-implements that rule. What the machine does not keep -- every window flown,
with whether its estimate was accepted and why not -- is read from the journaled events and
commands.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from groundtune.core.tuner import ManeuverRecord, Stop
from groundtune.errors import DataError, GroundtuneError
from groundtune.protocol import session as ses
from groundtune.session.journal import Journal, config_from_header, rebuild_session

__all__ = ["WindowSpan", "SessionHistory", "session_history", "zeta_wn_target"]

_ZETA_NAMES = ("zeta",)
_OMEGA_NAMES = ("omega_n_rad_s", "omega_n")


@dataclass(frozen=True)
class WindowSpan:
    """One window flown: maneuver number, role, vehicle-time span [s], accepted, why not."""

    number: int
    role: str
    t0_s: float
    t1_s: float
    accepted: bool
    reason: str = ""


@dataclass(frozen=True)
class SessionHistory:
    """A journaled session, rebuilt.

    Attributes
    ----------
    config : the session configuration of the journal's header.
    machine : the session machine after every journaled event.
    records : the accepted maneuvers in order (plan and observation).
    windows : every window flown, accepted or not, with its role.
    stop : the stop decision (None when the session did not finish).
    outcome : how the session ended (None when it did not).
    state : the machine's last state.
    """

    config: ses.SessionConfig
    machine: ses.Session
    records: tuple[ManeuverRecord, ...]
    windows: tuple[WindowSpan, ...]
    stop: Stop | None
    outcome: ses.Outcome | None
    state: str


def session_history(journal: Journal) -> SessionHistory:
    """Rebuild the session of ``journal`` (read by ``read_journal``).

    Raises
    ------
    DataError
        If the header's configuration cannot be rebuilt or the events do not replay.
    """
    config = config_from_header(journal.header)
    try:
        machine = rebuild_session(journal.events, config)
    except (GroundtuneError, ValueError, TypeError, KeyError) as err:
        raise DataError(f"the journal's events do not replay: {err}") from err
    records = () if machine.tuner_state is None else machine.tuner_state.history
    outcome = machine.outcome
    return SessionHistory(config, machine, records, _windows(journal, machine, records),
                          None if outcome is None else outcome.stop, outcome,
                          machine.state.value)


def _windows(journal: Journal, machine: ses.Session,
             records: tuple[ManeuverRecord, ...]) -> tuple[WindowSpan, ...]:
    roles = {r.plan.index: r.plan.role for r in records}
    if machine.plan is not None:
        roles.setdefault(machine.plan.index, machine.plan.role)
    rows: list[WindowSpan] = []
    for entry in journal.entries:
        ev = entry.event
        rejected = {c.maneuver: c.reasons for c in entry.commands if isinstance(c, ses.Rejected)}
        if isinstance(ev, ses.ManeuverWindowReady):
            rows.append(WindowSpan(ev.maneuver + 1, roles.get(ev.maneuver, "update"),
                                   float(ev.start_s), float(ev.end_s), False, "no estimate"))
        elif isinstance(ev, ses.EstimateReady) and rows:
            reasons = rejected.get(ev.maneuver)
            rows[-1] = replace(rows[-1], accepted=reasons is None,
                               reason="; ".join(reasons or ()))
        elif isinstance(ev, ses.EstimateFailed) and rows:
            rows[-1] = replace(rows[-1], accepted=False, reason=ev.reason)
    return tuple(rows)


def zeta_wn_target(config: ses.SessionConfig) -> tuple[float, float, float, float] | None:
    """(zeta_d, omega_n_d, threshold_zeta, threshold_omega) of the tuner, if it tunes both."""
    names = config.tuner.metric_names
    iz = next((i for i, n in enumerate(names) if n in _ZETA_NAMES), None)
    iw = next((i for i, n in enumerate(names) if n in _OMEGA_NAMES), None)
    if iz is None or iw is None:
        return None
    t, h = config.tuner.targets, config.tuner.thresholds
    return t[iz], t[iw], h[iz], h[iw]
