"""ClockGap and the driver's link check: a radio cut that a stalled ground station half-missed
(it read a backlog of old messages during the cut, so its wall clock saw less than the link
timeout of silence) is still a link loss by the vehicle's own clock. Measured in the fault
matrix on a loaded machine: an 8-s cut at 10x came through as a 70-s jump of the vehicle clock
with no LinkLost; the session flew on from a window with a hole in it."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from groundtune.protocol import session as ses
from groundtune.session.app import LiveDriver
from groundtune.session.link_patience import ClockGap


def _msg(t_s: float) -> Any:
    return SimpleNamespace(time_boot_ms=int(round(t_s * 1e3)))


def test_a_jump_beyond_the_limit_is_a_gap_and_small_steps_late_packets_are_not() -> None:
    gap = ClockGap(limit_s=50.0)
    for t in [10.0, 10.2, 10.4, 9.0, 10.6, 40.0, 60.0, 85.0]:  # late 9.0; jumps of 29.4, 20, 25
        gap.feed(_msg(t))
    assert gap.gap is None
    gap.feed(SimpleNamespace())  # no boot clock: ignored
    gap.feed(_msg(135.5))
    assert gap.gap == (85.0, 135.5)
    gap.feed(_msg(300.0))
    assert gap.gap == (85.0, 135.5)  # the first jump is the one reported


def test_a_restart_going_back_is_not_a_gap() -> None:
    gap = ClockGap(limit_s=5.0)
    for t in [100.0, 100.1, 0.5, 0.6, 3.0, 4.0]:
        gap.feed(_msg(t))
    assert gap.gap is None


def test_the_driver_calls_a_jump_of_the_vehicle_clock_a_link_loss() -> None:
    fed: list[ses.Event] = []
    drv: Any = LiveDriver.__new__(LiveDriver)
    drv.conn = SimpleNamespace(link_timeout_s=5.0, check_link=lambda: None)
    drv.tel = SimpleNamespace(latest_time_s=265.4)
    drv._link_lost, drv.say, drv.feed = False, lambda _s: None, fed.append
    drv._clock_gap = ClockGap(5.0 * 10.0)
    drv._check_link()
    assert fed == []  # no jump: the wall-clock check (here: fine) decides
    drv._clock_gap.feed(_msg(195.6))
    drv._clock_gap.feed(_msg(265.4))
    drv._check_link()
    assert len(fed) == 1 and isinstance(fed[0], ses.LinkLost) and drv._link_lost
    drv._check_link()
    assert len(fed) == 1  # once
