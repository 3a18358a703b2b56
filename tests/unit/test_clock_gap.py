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


def _fed(gap: ClockGap, times: list[float], rate: float, wall0: float = 0.0) -> None:
    """Messages read at the wall times a vehicle clock of ``rate`` x real time implies."""
    for t in times:
        gap.feed(_msg(t), wall_s=wall0 + t / rate)


def _stream(t0: float, t1: float, step: float = 0.5) -> list[float]:
    return [t0 + step * k for k in range(int(round((t1 - t0) / step)) + 1)]


def test_a_jump_beyond_the_timeout_is_a_gap_and_small_steps_late_packets_are_not() -> None:
    gap = ClockGap(timeout_s=5.0, speedup=10.0)
    _fed(gap, _stream(0.0, 100.0) + [100.2, 100.4, 99.0, 100.6, 130.0, 150.0, 175.0],
         rate=10.0)
    assert gap.gap is None  # late 99.0; jumps of 29.4, 20, 25 vehicle s < 50
    gap.feed(SimpleNamespace(), wall_s=18.0)  # no boot clock: ignored
    gap.feed(_msg(225.5), wall_s=22.6)
    assert gap.gap == (175.0, 225.5)
    gap.feed(_msg(400.0), wall_s=40.0)
    assert gap.gap == (175.0, 225.5)  # the first jump is the one reported


def test_nothing_is_judged_before_the_clock_rate_was_observed() -> None:
    gap = ClockGap(timeout_s=5.0, speedup=1.0, observe_s=10.0)
    _fed(gap, _stream(0.0, 1.0) + [60.0], rate=10.0)  # 6 wall s in: too early to tell
    assert gap.gap is None


def test_a_vehicle_faster_than_declared_is_judged_by_its_observed_clock() -> None:
    """``--connect`` to an 8x SITL without ``--speedup``: a 1-s stall of this station (8.4
    vehicle s missing) is no link loss; 8 s of silence (64 vehicle s) is one."""
    gap = ClockGap(timeout_s=5.0, speedup=1.0)
    _fed(gap, _stream(0.0, 200.0) + _stream(208.4, 300.0), rate=8.0)
    assert gap.gap is None
    gap.feed(_msg(364.0), wall_s=364.0 / 8.0)
    assert gap.gap is not None and gap.gap[1] == 364.0 and gap.gap[0] > 299.0


def test_a_restart_going_back_is_not_a_gap() -> None:
    gap = ClockGap(timeout_s=5.0)
    _fed(gap, _stream(0.0, 100.0), rate=1.0)
    for t in [100.1, 0.5, 0.6, 3.0, 4.0]:
        gap.feed(_msg(t), wall_s=101.0 + t)
    assert gap.gap is None


def test_the_driver_calls_a_jump_of_the_vehicle_clock_a_link_loss() -> None:
    fed: list[ses.Event] = []
    drv: Any = LiveDriver.__new__(LiveDriver)
    drv.conn = SimpleNamespace(link_timeout_s=5.0, check_link=lambda: None)
    drv.tel = SimpleNamespace(latest_time_s=265.4)
    drv._link_lost, drv.say, drv.feed = False, lambda _s: None, fed.append
    drv._clock_gap = ClockGap(5.0, 10.0)
    _fed(drv._clock_gap, _stream(0.0, 195.5), rate=10.0)
    drv._check_link()
    assert fed == []  # no jump: the wall-clock check (here: fine) decides
    drv._clock_gap.feed(_msg(265.4), wall_s=27.6)
    drv._check_link()
    assert len(fed) == 1 and isinstance(fed[0], ses.LinkLost) and drv._link_lost
    drv._check_link()
    assert len(fed) == 1  # once
