"""A live SITL maneuver recorded to tlog: the replay identifies exactly what the live run did."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest

from groundtune.commands.replay import identify_windows, replay_tlog
from groundtune.core.identify import IdentifyOptions
from groundtune.link._mav import mavlink
from groundtune.link.connection import Connection
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry, find_windows
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SPEEDUP = 4.0
EXC_DURATION_S = 10.0


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def _fly(conn: Connection, tel: Telemetry) -> None:
    """Onboard multisine (docs/contracts.md: MAV_CMD_USER_1), then wait for its end + tail."""
    acks: list[int] = []
    conn.add_listener(lambda m: acks.append(m.result) if m.get_type() == "COMMAND_ACK" else None)
    conn.pump(1.5 / SPEEDUP + 0.3)  # lead: trimmed flight before the maneuver
    conn.mav.command_long_send(1, 1, 31010, 0, 0, 2.0, EXC_DURATION_S, 0.1, 2.0, 0, 0)
    deadline = time.monotonic() + 2.0 * EXC_DURATION_S + 5.0  # slack for a loaded machine
    started = False
    while time.monotonic() < deadline:
        conn.pump(0.1)
        s = tel.series("excitation_id")
        started = started or bool(np.any(s.values != 0))
        if started and s.values.size and s.values[-1] == 0:
            break
    conn.pump(2.0 / SPEEDUP + 0.2)  # tail
    assert acks and acks[0] == mavlink.MAV_RESULT_ACCEPTED, acks
    assert started


def test_live_run_and_its_tlog_identify_identically(tmp_path: Path) -> None:
    port = _free_port()
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=SPEEDUP, seed=2),
                        sim=make_simulation(seed=2))
    server.start()
    tlog = tmp_path / "live.tlog"
    profile = load_profile("sitl")
    tel = Telemetry(profile)
    conn = Connection(f"udpin:127.0.0.1:{port}", tlog=tlog)
    conn.add_listener(tel.feed)
    t_open = time.monotonic()
    try:
        conn.wait_vehicle(5.0)
        _fly(conn, tel)
        on_disk, wall_s = tlog.stat().st_size, time.monotonic() - t_open  # before closing
    finally:
        conn.close()
        server.stop()
        server.close()
    final = tlog.stat().st_size
    assert final - on_disk <= final / wall_s * 1.0  # a crash would lose at most ~1 s
    windows = find_windows(tel)
    assert len(windows) == 1 and windows[0].source == "excitation"
    assert windows[0].duration_s == pytest.approx(EXC_DURATION_S + 2.5, abs=0.2)  # lead 1, tail 1.5
    options = IdentifyOptions()
    [live] = identify_windows(tel, windows, options=options)
    assert live.ok, live.error
    replayed = replay_tlog(tlog, spans=[(windows[0].t0_s, windows[0].t1_s)], options=options)
    assert not replayed.stats.damaged and replayed.stats.messages >= conn.received
    assert replayed.stats.by_type.get("COMMAND_LONG") == 1  # what we sent is recorded too
    [again] = replayed.maneuvers
    a, b = live.identification, again.identification
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.loes.theta, b.loes.theta)
    np.testing.assert_array_equal(a.loes.cov, b.loes.cov)
    np.testing.assert_array_equal(a.metrics.values, b.metrics.values)
    assert a.delay.tau_s == b.delay.tau_s
    # and it is the SITL's delay (docs/contracts.md: equivalent delay about 0.049 s)
    assert a.delay.tau_s == pytest.approx(0.049, abs=0.012)
    detected = replay_tlog(tlog, options=options)  # windows found again in the file
    assert [m.window for m in detected.maneuvers] == windows
