"""LiveDriver: a suspected vehicle restart (a run of packets whose boot clock went back) is
confirmed by the clock staying behind; a link that delays packets unevenly, whose next packets
show the newest time again, is not a restart (the fault matrix's delay cell at 10x: a 0.3-s
delay spread is 3 s of vehicle time)."""

from __future__ import annotations

from typing import Any

from groundtune.session.app import LiveDriver, RebootDetector


class _Msg:
    def __init__(self, t_s: float) -> None:
        self.time_boot_ms = int(t_s * 1000)

    def get_srcSystem(self) -> int:  # noqa: N802 (pymavlink's name)
        return 1


class _Link:
    target_system = 1

    def __init__(self, times_s: list[float]) -> None:
        self.times_s, self.listeners = times_s, []  # type: ignore[var-annotated]

    def add_listener(self, fn: Any) -> None:
        self.listeners.append(fn)

    def remove_listener(self, fn: Any) -> None:
        self.listeners.remove(fn)

    def pump(self, seconds: float) -> int:
        for t in self.times_s:
            for fn in list(self.listeners):
                fn(_Msg(t))
        return len(self.times_s)


def _driver(next_times_s: list[float]) -> Any:
    drv = LiveDriver.__new__(LiveDriver)
    drv.conn = _Link(next_times_s)
    drv._reboot = RebootDetector(drop_s=2.0, run=3)
    for t in (100.0, 100.1, 97.0, 97.1, 97.2):  # three packets 3 s behind the newest
        drv._reboot.feed(_Msg(t))
    assert drv._reboot.reason is not None
    return drv


def test_late_packets_followed_by_the_newest_time_are_not_a_restart() -> None:
    assert _driver([97.3, 100.2, 100.3])._clock_came_back()


def test_a_clock_that_stays_behind_is_a_restart() -> None:
    assert not _driver([3.0, 3.1, 3.2])._clock_came_back()
