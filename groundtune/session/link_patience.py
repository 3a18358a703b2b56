"""Link operations that survive stalls of the ground station itself.

A ground station that was stalled (a loaded machine, a slow disk) finds a backlog of telemetry
waiting, behind which the vehicle's answers queue. :func:`backlog` and :func:`catch_up` read it;
:func:`patiently` re-tries a parameter operation that timed out while the station was behind
(the answer may be in that backlog); :class:`RebootDetector` tells a vehicle reboot from late
telemetry.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, TypeVar

from groundtune.errors import ParamTimeout
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO

__all__ = ["patiently", "read_patiently", "echoed_value", "backlog", "catch_up", "RebootDetector"]

T = TypeVar("T")
_CATCH_UP_S = 5.0  # wall seconds spent at most reading a backlog before a command
_PATIENT_ROUNDS = 4  # parameter operations re-tried this often while the station is behind
_BACKLOG_MESSAGES = 50  # messages waiting after a timeout that mean "behind", not "silent"


def patiently(conn: Connection, op: Callable[[], T], answered: Callable[[], T | None],
              rounds: int = _PATIENT_ROUNDS) -> T:
    """Run a parameter operation that stalls of the ground station must not fail.

    When ``op`` times out while telemetry was waiting (the ground station is behind the
    vehicle, and the answer may be in that backlog), the backlog is read and ``answered()``
    asked whether the answer came after all (e.g. the echo of the value written is now in the
    parameter cache); if not, the operation is tried again, up to ``rounds`` times. A timeout
    with nothing waiting is the vehicle's silence and is raised at once.
    """
    for attempt in range(rounds + 1):
        try:
            return op()
        except ParamTimeout:
            behind = backlog(conn) >= _BACKLOG_MESSAGES
            got = answered()
            if got is not None:
                return got
            if not behind or attempt == rounds:
                raise
    raise AssertionError("unreachable")


def echoed_value(params: ParamIO, name: str, value: float) -> float | None:
    """The vehicle's echo of ``value`` for ``name`` if it is in the parameter cache."""
    entry = params.cache.get(name)
    if entry is None or not abs(entry.value - value) <= 1e-4 * abs(value) + 1e-7:
        return None
    return entry.value


def read_patiently(conn: Connection, params: ParamIO, name: str) -> float:
    def cached() -> float | None:
        entry = params.cache.get(name)
        return None if entry is None else entry.value
    return patiently(conn, lambda: params.read(name), cached)


def backlog(conn: Connection, max_s: float = _CATCH_UP_S) -> int:
    """Read the messages already waiting (at most ``max_s`` wall seconds); how many."""
    end, count = time.monotonic() + max_s, 0
    while time.monotonic() < end and conn.recv(0.0) is not None:
        count += 1
    return count


def catch_up(conn: Connection, max_s: float = _CATCH_UP_S) -> bool:
    """Read every message already waiting (at most ``max_s`` wall seconds); True when the
    socket was emptied. A ground station that was stalled has a backlog of telemetry behind
    which the vehicle's answers queue: a command sent after reading it goes out at the vehicle's
    present, and its answer is not mistaken for a late one."""
    end = time.monotonic() + max_s
    while time.monotonic() < end:
        if conn.recv(0.0) is None:
            return True
    return False


class RebootDetector:
    """Notices a vehicle restart: its boot clock (``time_boot_ms``) starts again from zero.

    A restarted vehicle has reloaded its stored parameters, so the gains the session set may be
    gone while the link never dropped. A restart is taken as ``run`` consecutive messages all at
    least ``drop_s`` behind the newest boot time seen (a late or reordered packet is alone).
    """

    def __init__(self, drop_s: float = 2.0, run: int = 20) -> None:
        self.drop_s, self.run = drop_s, run
        self.newest_s = -math.inf
        self._behind = 0
        self.reason: str | None = None
        self.reported = False

    def feed(self, msg: Any) -> None:
        """Take one vehicle message (those without ``time_boot_ms`` are ignored)."""
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is None or self.reason is not None:
            return
        t_s = float(t_ms) / 1000.0
        if t_s >= self.newest_s - self.drop_s:
            self.newest_s, self._behind = max(self.newest_s, t_s), 0
            return
        self._behind += 1
        if self._behind >= self.run:
            self.reason = f"boot time went back from {self.newest_s:.1f} s to {t_s:.1f} s"


class ClockGap:
    """Notices vehicle silence after the fact, from the vehicle's own clock.

    The link timeout judges silence by the ground station's wall clock: a station that was
    stalled (a loaded machine) reads a backlog of old messages during a radio cut and sees a
    shorter silence than the vehicle's. The vehicle's boot clock (``time_boot_ms``) does not
    stall: a forward jump between the newest message and the next of more than the link
    timeout, in the vehicle's clock, is a silence that long, whatever the station was doing
    (a station blind for that long through its own stall, its receive buffer overflowing,
    counts too). The vehicle's clock rate is the larger of the declared ``speedup`` and the
    rate observed over at least ``observe_s`` wall seconds (a SITL run faster than declared
    must not turn a short stall into a loss); nothing is judged before that. Late and
    reordered packets are behind the newest, never a jump; a restart goes back
    (:class:`RebootDetector`).
    """

    def __init__(self, timeout_s: float, speedup: float = 1.0, observe_s: float = 10.0) -> None:
        self.timeout_s, self.speedup, self.observe_s = timeout_s, speedup, observe_s
        self.newest_s = -math.inf
        self._first: tuple[float, float] | None = None  # (wall s, vehicle s) of the first one
        self.gap: tuple[float, float] | None = None  # (from, to) vehicle s of the first jump

    def limit_s(self, wall_s: float) -> float:
        """The largest forward jump [vehicle s] that is not a silence of the timeout."""
        if self._first is None or wall_s - self._first[0] < self.observe_s:
            return math.inf
        observed = (self.newest_s - self._first[1]) / (wall_s - self._first[0])
        return self.timeout_s * max(self.speedup, observed)

    def feed(self, msg: Any, wall_s: float | None = None) -> None:
        """Take one vehicle message (those without ``time_boot_ms`` are ignored) read at wall
        time ``wall_s`` (default: now)."""
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is None:
            return
        wall = time.monotonic() if wall_s is None else wall_s
        t_s = float(t_ms) / 1000.0
        if self._first is None:
            self._first = (wall, t_s)
        elif self.gap is None and t_s - self.newest_s > self.limit_s(wall):
            self.gap = (self.newest_s, t_s)
        self.newest_s = max(self.newest_s, t_s)
