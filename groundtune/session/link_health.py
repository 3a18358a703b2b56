"""The live session's telemetry link: what to stream (the link budget) and whether it copes.

:func:`request_telemetry` asks the vehicle for its profile's streams, or, with a link budget,
for the plan of :func:`groundtune.link.link_budget.plan_link` (needed messages at the band's
lowest rate, the others off), printing the plan and noting it in the journal.

:class:`LinkMonitor` listens to every message and watches the MAVLink sequence numbers of each
system/component: gaps are packets lost on the way (radio, relay, or a ground station too busy
to empty its receive buffer). It also measures how late the samples arrive: the vehicle's
SYSTEM_TIME gives its boot time on the wall clock (``time_unix_usec`` less ``time_boot_ms``),
so a message stamped ``time_boot_ms`` was sent at boot + time_boot_ms / ``clock_rate`` (the
vehicle clock's speed, 1 for a real vehicle) and is late by the difference to its arrival: a
queue in the radio (or in this computer) makes every sample late. After a grace of
:data:`GRACE_S` (the streams asked for before drain from the link), when the loss over a window
of packets passes :data:`LOSS_WARN_FRACTION`, it says once, in the progress output and the
journal, how much is lost, how late the samples come (when more than :data:`LATE_WARN_S`), and
what to do.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from groundtune.errors import GroundtuneError
from groundtune.link.connection import Connection
from groundtune.link.link_budget import (
    LinkPlan,
    format_plan,
    minimum_budget_bps,
    plan_link,
    unused_signals,
)
from groundtune.link.signal_map import VehicleProfile
from groundtune.session.journal import JournalWriter
from groundtune.session.scenario import Scenario

__all__ = ["LinkMonitor", "start_telemetry", "request_telemetry", "minimum_for",
           "scenario_unused_signals", "check_link_budget",
           "LOSS_WARN_FRACTION", "LOSS_WINDOW_PACKETS"]

Progress = Callable[[str], None]
LOSS_WARN_FRACTION = 0.05
LOSS_WINDOW_PACKETS = 500  # received + lost packets per judgement
GRACE_S = 3.0  # wall seconds after the stream request not judged (the old streams drain)
LATE_WARN_S = 0.2  # samples this late (median of a window) are reported: a queue building up


def start_telemetry(conn: Connection, profile: VehicleProfile, scenario: Scenario,
                    progress: Progress, journal: JournalWriter, *, budget_bps: float | None,
                    speedup: float, signed: bool) -> LinkMonitor:
    """Request the streams (by ``budget_bps``, else the profile's ``link_budget_bps``, else all
    the profile's streams) and attach a :class:`LinkMonitor` that warns of overload;
    ``speedup`` is the vehicle clock's rate (vehicle seconds per wall second)."""
    budget = budget_bps if budget_bps is not None else profile.link_budget_bps
    request_telemetry(conn, profile, scenario, budget, speedup=speedup, signed=signed,
                      progress=progress, journal=journal)
    monitor = LinkMonitor(progress, journal, budgeted=budget is not None, clock_rate=speedup,
                          minimum_bps=minimum_for(profile, scenario, speedup=speedup,
                                                  signed=signed))
    conn.add_listener(monitor.feed)
    return monitor


def check_link_budget(profile: VehicleProfile, scenario: Scenario, budget_bps: float | None, *,
                      speedup: float, signed: bool) -> None:
    """Refuse a budget (given, else the profile's) that cannot carry the plan, before anything
    is connected or written: the plan needs no vehicle. Raises LinkBudgetError."""
    budget = budget_bps if budget_bps is not None else profile.link_budget_bps
    if budget is not None:
        _plan(profile, scenario, budget, speedup=speedup, signed=signed)


def request_telemetry(conn: Connection, profile: VehicleProfile, scenario: Scenario,
                      budget_bps: float | None, *, speedup: float, signed: bool,
                      progress: Progress, journal: JournalWriter) -> LinkPlan | None:
    """Request the streams (by the budget when one is given); the plan, or None."""
    if budget_bps is None:
        conn.request_streams(profile.streams_hz)
        return None
    plan = _plan(profile, scenario, budget_bps, speedup=speedup, signed=signed)
    progress(format_plan(plan))
    journal.note("link_budget", budget_bps=budget_bps, bytes_per_s=plan.bytes_per_s,
                 share=plan.share, rates_hz=plan.rates_hz())
    conn.request_streams(plan.rates_hz())
    return plan


@dataclass
class _Window:
    received: int = 0
    lost: int = 0
    bytes: int = 0
    t0: float = field(default_factory=time.monotonic)
    late_s: list[float] = field(default_factory=list)


class LinkMonitor:
    """Packet loss from sequence gaps per system/component (see the module doc)."""

    def __init__(self, progress: Progress, journal: JournalWriter | None, *,
                 minimum_bps: int | None = None, budgeted: bool = False,
                 window_packets: int = LOSS_WINDOW_PACKETS, grace_s: float = GRACE_S,
                 clock_rate: float = 1.0, wall_clock: Callable[[], float] = time.time) -> None:
        self.say, self.journal = progress, journal
        self.clock_rate, self._wall = clock_rate, wall_clock
        self._boot_unix_s: float | None = None
        self.late_s: list[float] = []  # median lateness of each judged window [s]
        self.minimum_bps, self.budgeted = minimum_bps, budgeted
        self.window_packets = window_packets
        self._judge_from = time.monotonic() + grace_s
        self._last_seq: dict[tuple[int, int], int] = {}
        self._win = _Window()
        self.received = self.lost = 0
        self.warned: str | None = None

    @property
    def loss(self) -> float:
        """Fraction of packets lost since the start."""
        total = self.received + self.lost
        return self.lost / total if total else 0.0

    def feed(self, msg: Any) -> None:
        key = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        gap = self._gap(key, int(msg.get_seq()))
        self.received += 1
        self.lost = max(0, self.lost + gap)
        w = self._win
        w.received, w.lost = w.received + 1, max(0, w.lost + gap)
        w.bytes += len(msg.get_msgbuf())
        self._time(msg, w)
        if time.monotonic() < self._judge_from:
            self._win = _Window()
        elif w.received + w.lost >= self.window_packets:
            self._judge(w)
            self._win = _Window()

    def _gap(self, key: tuple[int, int], seq: int) -> int:
        """Packets lost before this one (-1: a late packet counted lost before, now come)."""
        last = self._last_seq.get(key)
        ahead = 1 if last is None else (seq - last) % 256
        if ahead == 0:  # a duplicate
            return 0
        if ahead > 128:  # behind the newest: reordered (or a late duplicate), not 128+ lost
            return -1
        self._last_seq[key] = seq
        return ahead - 1

    def _time(self, msg: Any, w: _Window) -> None:
        """The vehicle's boot time on the wall clock (SYSTEM_TIME), and each stamped message's
        lateness against it."""
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is None:
            return
        if msg.get_type() == "SYSTEM_TIME":
            unix_us = int(msg.time_unix_usec)
            self._boot_unix_s = unix_us * 1e-6 - t_ms * 1e-3 if unix_us > 0 else None
        elif self._boot_unix_s is not None:
            sent = self._boot_unix_s + t_ms * 1e-3 / self.clock_rate
            w.late_s.append(self._wall() - sent)

    @property
    def late_rise_s(self) -> float:
        """How much later the samples of the last judged window came than those of the first."""
        return self.late_s[-1] - self.late_s[0] if self.late_s else 0.0

    def _judge(self, w: _Window) -> None:
        loss = w.lost / (w.received + w.lost)
        late = statistics.median(w.late_s) if w.late_s else None
        if late is not None:
            self.late_s.append(late)
        if loss < LOSS_WARN_FRACTION or self.warned is not None:
            return
        carried_bps = 8.0 * w.bytes / max(1e-3, time.monotonic() - w.t0)
        self.warned = self._advice(loss, carried_bps, late)
        self.say(self.warned)
        if self.journal is not None:
            self.journal.note("link_overload", loss=loss, carried_bps=carried_bps,
                              late_s=late, late_rise_s=self.late_rise_s, advice=self.warned)

    def _advice(self, loss: float, carried_bps: float, late_s: float | None = None) -> str:
        head = f"telemetry is losing {loss:.0%} of packets (MAVLink sequence gaps)"
        if late_s is not None and late_s >= LATE_WARN_S:
            head += (f" and its samples arrive {late_s:.2f} s late (a queue building up in the "
                     "radio or in this computer)")
        suggest = int(carried_bps * 0.8 // 1000 * 1000)
        if self.minimum_bps is not None and suggest < self.minimum_bps:
            return (f"{head}: the link carries about {carried_bps:.0f} bit/s, less than the "
                    f"{self.minimum_bps} bit/s the identification needs at the lowest rates; "
                    "use a faster link or a slower clock (--speedup)")
        if self.budgeted:
            return f"{head}: lower the link budget, try --link-budget {max(suggest, 1000)}"
        return (f"{head}: the link or this computer cannot carry the telemetry; try "
                f"--link-budget {max(suggest, self.minimum_bps or 1000)}")


def minimum_for(profile: VehicleProfile, scenario: Scenario, *, speedup: float,
                signed: bool) -> int | None:
    """The smallest budget [bit/s] of this identification (None: the profile cannot plan)."""
    try:
        plan = _plan(profile, scenario, 1e12, speedup=speedup, signed=signed)
    except GroundtuneError:  # a profile the planner cannot serve: no suggestion
        return None
    return minimum_budget_bps(plan)


def scenario_unused_signals(scenario: Scenario) -> tuple[str, ...]:
    """Record signals the scenario's identification never reads (not streamed, not checked)."""
    opts = scenario.identify_options()
    return unused_signals(opts.method, opts.channels)


def _plan(profile: VehicleProfile, scenario: Scenario, budget_bps: float, *, speedup: float,
          signed: bool) -> LinkPlan:
    return plan_link(profile, scenario.identify_options().band_hz, budget_bps,
                     excitation_source=str(scenario.excitation["source"]), signed=signed,
                     speedup=speedup, unused=scenario_unused_signals(scenario))
