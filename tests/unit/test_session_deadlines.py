"""Deadlines of the session machine that survive stalls of the ground station (issue 15).

A ground station that stalls (or is still reading a backlog of telemetry) while the vehicle flies
on sees vehicle time leap. The maneuver's deadline counts from the vehicle's acknowledgement of
the excitation, and when ticks carry the ground station's wall clock a deadline also needs
``min_wall_s`` of it: these tests drive the machine through such a stall and check both rules,
and that a maneuver that really never comes still times out.
"""

from __future__ import annotations

from _gt_synthetic_plant import session_config

from groundtune.protocol import session as ses

PRE = (("SAS_KALPHA", 0.0), ("SAS_KQ", 0.0))
WINDOW_S = 13.0  # the synthetic plan: lead 1.5 + 10 + tail 1.5
MARGIN_S = 10.0


def _exciting(**kw: object) -> ses.Session:
    """A session in EXCITING for maneuver 1, started at vehicle time 2 s."""
    s = ses.Session(session_config(settle_s=1.0, window_margin_s=MARGIN_S, **kw))
    s.handle(ses.Start(1.0, PRE))
    (cmd,) = s.handle(ses.Tick(2.0, wall_s=100.0))
    assert isinstance(cmd, ses.StartExcitation) and s.state is ses.State.EXCITING
    return s


def test_the_maneuver_deadline_counts_from_the_vehicles_acknowledgement() -> None:
    s = _exciting()
    # the ground station was 30 s of vehicle time behind when it sent the command: the ack
    # shows up at 32 s, the window at 47 s, both long after 2 + 13 + 10 = 25 s
    assert s.handle(ses.ExcitationStarted(32.0, 0)) == []
    assert s.next_deadline() == 32.0 + WINDOW_S + MARGIN_S
    assert s.handle(ses.Tick(40.0, wall_s=110.0)) == [] and s.state is ses.State.EXCITING
    (ident,) = s.handle(ses.ManeuverWindowReady(47.0, 0, 30.5, 45.5))
    assert isinstance(ident, ses.Identify) and s.state is ses.State.IDENTIFYING


def test_without_the_acknowledgement_the_same_stall_times_out() -> None:
    s = _exciting()
    (fin,) = s.handle(ses.Tick(40.0, wall_s=104.0))
    assert isinstance(fin, ses.Finish) and "timeout in state exciting" in fin.outcome.reason


def test_an_acknowledgement_of_another_maneuver_does_not_move_the_deadline() -> None:
    s = _exciting()
    s.handle(ses.ExcitationStarted(32.0, 5))
    assert s.next_deadline() == 2.0 + WINDOW_S + MARGIN_S


def test_vehicle_time_leaping_during_a_stall_needs_wall_time_too() -> None:
    s = _exciting(min_wall_s=3.0)
    # armed by the tick at wall 100 s: the wall part of the deadline ends at 103 s
    assert s.handle(ses.Tick(30.0, wall_s=100.5)) == [] and s.state is ses.State.EXCITING
    assert s.handle(ses.Tick(60.0, wall_s=102.9)) == [] and s.state is ses.State.EXCITING
    (fin,) = s.handle(ses.Tick(61.0, wall_s=103.0))
    assert isinstance(fin, ses.Finish) and "timeout in state exciting" in fin.outcome.reason


def test_ticks_without_a_wall_clock_keep_vehicle_time_deadlines() -> None:
    s = ses.Session(session_config(settle_s=1.0, window_margin_s=MARGIN_S, min_wall_s=1e9))
    s.handle(ses.Start(1.0, PRE))
    s.handle(ses.Tick(2.0))
    (fin,) = s.handle(ses.Tick(2.0 + WINDOW_S + MARGIN_S))
    assert isinstance(fin, ses.Finish) and fin.outcome.state == "aborted"


def test_the_wall_part_restarts_with_each_new_deadline() -> None:
    s = _exciting(min_wall_s=3.0)
    s.handle(ses.Tick(3.0, wall_s=150.0))
    # the ack re-arms: its wall part counts from the newest wall clock (150 s), not from 100 s
    s.handle(ses.ExcitationStarted(10.0, 0))
    assert s.handle(ses.Tick(40.0, wall_s=152.0)) == [] and s.state is ses.State.EXCITING
    (fin,) = s.handle(ses.Tick(41.0, wall_s=153.5))
    assert isinstance(fin, ses.Finish)


def test_a_wall_clock_that_went_back_restarts_the_wall_part() -> None:
    """A resumed session's ticks come from another process (or boot): its wall clock may be
    behind the journal's. The wall part then counts from the new clock, it never waits for the
    old one to be reached again."""
    s = _exciting(min_wall_s=3.0)
    assert s.handle(ses.Tick(10.0, wall_s=5.0)) == []  # clock now 95 s behind the journal's
    assert s.handle(ses.Tick(40.0, wall_s=7.9)) == [] and s.state is ses.State.EXCITING
    (fin,) = s.handle(ses.Tick(41.0, wall_s=8.1))
    assert isinstance(fin, ses.Finish)
