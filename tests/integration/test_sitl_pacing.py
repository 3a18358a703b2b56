"""The built-in SITL waits for its reader; a real-vehicle-like SITL does not; a stalled ground
station is not a lost link.

In-process SITL at 20x real time on loopback UDP. Truth: the SITL's own vehicle clock
(``SitlServer.vehicle_time_s``) against the newest vehicle time the ground station read, and the
MAVLink sequence numbers of everything it received (a gap is a datagram lost, e.g. in the
overflowing receive buffer of a station that stopped reading).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from groundtune.errors import LinkLost
from groundtune.link.connection import Connection
from groundtune.session.builtin_sitl import READ_REPORT_NAME, ReadReporter, free_udp_port
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation, pacing
from sitl_bridge.server.cli import warm_up

pytestmark = pytest.mark.integration

LEAD_S = 0.5


class SeqGaps:
    """Counts datagrams missing from the vehicle's MAVLink sequence."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.missing = self.received = 0

    def __call__(self, msg: Any) -> None:
        if msg.get_srcSystem() != 1:
            return
        seq = int(msg.get_seq())
        if self.last is not None:
            self.missing += (seq - self.last - 1) % 256
        self.last, self.received = seq, self.received + 1


def _serve(port: int, lead_s: float | None) -> SitlServer:
    sim = make_simulation(seed=1)
    warm_up(sim)  # the compiled path is loaded before the clock starts
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=20.0, seed=1,
                                     reader_lead_s=lead_s), sim=sim)
    server.start()
    return server


@pytest.fixture(params=[LEAD_S, None], ids=["waits", "real-vehicle"])
def link(request: pytest.FixtureRequest) -> Iterator[tuple[SitlServer, Connection, float | None]]:
    port = free_udp_port()
    conn = Connection(f"udpin:127.0.0.1:{port}")
    server = _serve(port, request.param)
    try:
        yield server, conn, request.param
    finally:
        conn.close()
        server.stop()
        server.close()


def test_the_clock_waits_for_a_station_that_stops_reading(
        link: tuple[SitlServer, Connection, float | None]) -> None:
    server, conn, lead_s = link
    reporter, gaps = ReadReporter(conn), SeqGaps()
    conn.add_listener(reporter)
    conn.add_listener(gaps)
    conn.wait_vehicle(10.0)
    end = time.monotonic() + 30.0
    while reporter.newest_ms < 2000 and time.monotonic() < end:  # 2 s of telemetry read
        conn.pump(0.1)
    read_s = reporter.newest_ms / 1000.0
    time.sleep(2.0)  # the station stalls: nothing read, nothing reported
    ahead_s = server.vehicle_time_s - read_s
    conn.pump(1.0)
    if lead_s is not None:
        assert reporter.sent > 0
        assert ahead_s <= lead_s + 1e-3, ahead_s  # held at the last report + the lead
        assert gaps.missing == 0, (gaps.missing, gaps.received)
        assert reporter.newest_ms / 1000.0 > read_s + lead_s  # and it goes on afterwards
    else:
        assert ahead_s > 3.0, ahead_s  # a real vehicle flies on (20x: ~40 s in 2 s)


def test_read_reports_are_the_sitls_protocol() -> None:
    assert READ_REPORT_NAME == pacing.READ_REPORT_NAME


def test_without_reports_the_clock_runs_free_after_the_release_time(
        monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [100.0]
    monkeypatch.setattr(pacing.time, "monotonic", lambda: clock[0])
    pace = pacing.ReaderPace(1.0)
    assert pace.limit_us() is None and not pace.held(50_000_000)  # no reader yet: free

    class Report:
        name, time_boot_ms = b"GT_READ\x00\x00\x00", 5000

        def get_type(self) -> str:
            return "NAMED_VALUE_INT"

    assert pace.note(Report())
    assert pace.limit_us() == 6_000_000 and pace.held(6_000_000) and not pace.held(5_999_999)
    clock[0] += pacing.RELEASE_S + 0.1
    assert pace.limit_us() is None  # the reader is gone


def test_a_stalled_station_finds_the_heartbeats_waiting_and_a_silent_vehicle_is_lost() -> None:
    port = free_udp_port()
    conn = Connection(f"udpin:127.0.0.1:{port}", link_timeout_s=1.0)
    server = _serve(port, None)
    try:
        conn.wait_vehicle(10.0)
        conn.pump(0.3)
        time.sleep(2.0)  # stalled past the link timeout; heartbeats queue in the socket
        conn.check_link()  # reads them: not lost
        server.stop()
        while conn.recv(0.2) is not None:  # the rest of the backlog
            pass
        time.sleep(1.5)
        with pytest.raises(LinkLost, match="silent for"):
            conn.check_link()
    finally:
        conn.close()
        server.stop()
        server.close()
