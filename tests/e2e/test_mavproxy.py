"""A full tuning session through MAVProxy, as operators run it: MAVProxy holds the vehicle link
(``--master``) and forwards it to groundtune on one ``--out`` and to a second ground station, an
observer, on another.

Truth: the journal's confirmed writes (every PARAM_SET groundtune verified) and the SITL's own
gains at the end. The observer must see every one of those values in a PARAM_VALUE, in order:
the parameter traffic of one ground station reaches every other through the router. MAVProxy's
own GCS heartbeats must not be taken for the vehicle.
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.builtin_sitl import READ_LEAD_S, free_udp_port
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation
from sitl_bridge.server.cli import warm_up

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

SCENARIO = SCENARIO_DIR / "paper_model_based.toml"
SPEEDUP = 2.0  # MAVProxy parses every message in Python: at 8x it dropped 30 % of telemetry,
#               at 3x on a loaded machine (load 5) gaps of 0.4-0.6 s refused maneuver 1 three times
#               and at 2x beside the suite, two busy processes and two engineers (load 7) too:
#               the SITL now waits for groundtune's read reports, forwarded by MAVProxy, as the
#               built-in SITL does (its lead must exceed the 0.2-s report interval: at 0.1 s the
#               clock stalled between reports)


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def _mavproxy() -> Path:
    exe = Path(sys.executable).parent / "mavproxy.py"
    if not exe.is_file():
        pytest.fail(f"MAVProxy is a test dependency ('.[test]') but {exe} is missing")
    return exe


class Observer:
    """A second ground station on MAVProxy's other --out: records every PARAM_VALUE."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil

        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254,
                                               dialect="ardupilotmega")
        # all of the telemetry comes here too, read by a thread that shares this process with
        # the SITL: a loaded machine must not make the observer lose the PARAM_VALUEs it checks
        self.link.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        self.values: list[tuple[str, float]] = []
        self.heartbeats_from: set[tuple[int, int]] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.link.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "PARAM_VALUE":
                self.values.append((msg.param_id, float(msg.param_value)))
            elif msg.get_type() == "HEARTBEAT":
                self.heartbeats_from.add((msg.get_srcSystem(), msg.get_srcComponent()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.link.close()


@pytest.fixture
def routed(tmp_path: Path) -> Iterator[tuple[SitlServer, str, Observer]]:
    master, gcs, observer_port = free_udp_port(), free_udp_port(), free_udp_port()
    sim = make_simulation(sim_config(load_scenario(SCENARIO)), seed=8)
    warm_up(sim)  # first calls (compiled airframe, first excitation) before the clock runs
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", master), speedup=SPEEDUP, seed=8,
                                     reader_lead_s=READ_LEAD_S), sim=sim)
    server.start()
    observer = Observer(observer_port)
    proxy = subprocess.Popen(
        [str(_mavproxy()), f"--master=udpin:127.0.0.1:{master}",
         f"--out=udpout:127.0.0.1:{gcs}", f"--out=udpout:127.0.0.1:{observer_port}",
         "--daemon", "--nowait", "--streamrate=-1", "--default-modules=",
         f"--state-basedir={tmp_path / 'mavproxy'}"],
        stdin=subprocess.DEVNULL, stdout=(tmp_path / "mavproxy.log").open("wb"),
        stderr=subprocess.STDOUT)
    try:
        yield server, f"udpin:127.0.0.1:{gcs}", observer
    finally:
        proxy.terminate()
        try:
            proxy.wait(10)
        except subprocess.TimeoutExpired:
            proxy.kill()
            proxy.wait(5)
        observer.close()
        server.stop()
        server.close()


def _confirmed_writes(journal: Path) -> list[tuple[str, float]]:
    from groundtune.protocol import session as ses
    from groundtune.session.journal import read_journal

    return [(e.name, float(e.value)) for e in read_journal(journal).events
            if isinstance(e, ses.ParamConfirmed)]


def test_a_session_through_mavproxy_converges_and_the_observer_sees_every_write(
        routed: tuple[SitlServer, str, Observer], tmp_path: Path) -> None:
    server, url, observer = routed
    env = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")
    run = subprocess.run(
        [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario",
         str(SCENARIO), "--out", str(tmp_path / "run"), "--no-rrd", "--report-reads"],
        env=env, capture_output=True, text=True, timeout=480)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "vehicle 1/1 on" in run.stdout  # the SITL, not MAVProxy's own heartbeat (255)
    assert server.pace is not None and server.pace.reports > 0  # the reports came through
    writes = _confirmed_writes(tmp_path / "run" / "journal.jsonl")
    assert len(writes) >= 4, writes  # at least two updates of both gains
    final = dict(writes[-2:])
    assert server.sim.gains == pytest.approx((final["SAS_KALPHA"], final["SAS_KQ"]), rel=1e-6)
    seen = [(n, _f32(v)) for n, v in observer.values if n.startswith("SAS_")]
    i = 0
    for name, value in seen:  # every confirmed write, in order, among what the observer saw
        if i < len(writes) and (name, value) == (writes[i][0], _f32(writes[i][1])):
            i += 1
    assert i == len(writes), (writes, seen)
    assert (1, 1) in observer.heartbeats_from
