"""LiveDriver._live_estimate: every maneuver gets a live estimate in the Rerun sink, also when a
loaded or sped-up run polls it only a few times (a clean-clone CI run at 20x on 2 busy cores
logged none in 8 maneuvers: each maneuver's one poll inside the period came before enough data,
and the failed try used up the period); a try on too little data does not wait the period out."""

from __future__ import annotations

import math
import time
from typing import Any

from groundtune.session import live_identify
from groundtune.session.app import LiveDriver


def _driver(outcomes: list[bool]) -> tuple[Any, list[float]]:
    drv: Any = LiveDriver.__new__(LiveDriver)
    drv.sink = object()
    drv._next_live, drv._live_logged = -math.inf, set()
    drv._streaming = None  # the ground station streams no stick (LiveDriver.__init__)
    tries: list[float] = []

    def log(t_start: float, flown: Any = None) -> bool:
        tries.append(t_start)
        return outcomes.pop(0)

    drv._log_live_estimate = log
    return drv, tries


def test_a_try_on_too_little_data_does_not_wait_the_period_out() -> None:
    drv, tries = _driver([False, True])
    drv._live_estimate(0, 10.0)
    assert drv._next_live < time.monotonic() + live_identify._LIVE_PERIOD_S / 2
    time.sleep(max(0.0, drv._next_live - time.monotonic()) + 0.001)  # the duty's pause only
    drv._live_estimate(0, 10.0)
    assert len(tries) == 2 and drv._live_logged == {0}
    assert drv._next_live >= time.monotonic() + live_identify._LIVE_PERIOD_S / 2


def test_a_maneuver_without_a_live_estimate_gets_one_when_its_window_is_done() -> None:
    drv, tries = _driver([True, True])
    drv._next_live = time.monotonic() + 60.0  # the period is not up
    drv._live_estimate(3, 10.0)
    assert tries == []  # inside the period: nothing
    drv._live_estimate(3, 10.0, window_done=True)
    assert tries == [10.0] and drv._live_logged == {3}
    drv._next_live = time.monotonic() + 60.0
    drv._live_estimate(3, 10.0, window_done=True)  # already has one: the period holds
    assert tries == [10.0]


def test_no_sink_no_estimate() -> None:
    drv, tries = _driver([True])
    drv.sink = None
    drv._live_estimate(0, 10.0, window_done=True)
    assert tries == []


def test_no_live_estimate_while_the_ground_station_streams_the_stick() -> None:
    """An estimate takes ~50 ms of wall time: while streaming it would hold the stick (0.25 s
    of vehicle time at 5x, a sign pair flown unevenly); the window's end still gets one."""
    drv, tries = _driver([True])
    drv._streaming = (object(), 0.0)
    drv._live_estimate(2, 10.0)
    assert tries == []
    drv._live_estimate(2, 10.0, window_done=True)
    assert tries == [10.0] and drv._live_logged == {2}
