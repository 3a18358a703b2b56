"""A serial link: groundtune's Connection on the slave side of a pseudo-terminal pair, the SITL's
UDP endpoint bridged to the master side byte for byte (as a USB telemetry radio would carry it).

Truth: the SITL's own heartbeat ids, its parameter table and its in-process gains after a write.
Before pyserial was a dependency, opening a device path raised ``ModuleNotFoundError: serial``.
"""

from __future__ import annotations

import os
import pty
import selectors
import socket
import threading
from collections.abc import Iterator

import pytest

from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = pytest.mark.integration


class PtyBridge:
    """UDP socket (the SITL's ground address) <-> pty master; the slave is the 'serial port'."""

    def __init__(self) -> None:
        self.master_fd, slave_fd = pty.openpty()
        self.slave_path = os.ttyname(slave_fd)
        os.close(slave_fd)  # pyserial opens it by name
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", 0))
        self.address = self.udp.getsockname()
        self.vehicle: tuple[str, int] | None = None
        self.to_serial = self.from_serial = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> PtyBridge:
        self._thread.start()
        return self

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.udp, selectors.EVENT_READ, "udp")
        sel.register(self.master_fd, selectors.EVENT_READ, "pty")
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                if key.data == "udp":
                    data, self.vehicle = self.udp.recvfrom(65536)
                    os.write(self.master_fd, data)
                    self.to_serial += len(data)
                else:
                    try:
                        data = os.read(self.master_fd, 4096)
                    except OSError:  # slave closed
                        continue
                    self.from_serial += len(data)
                    if self.vehicle is not None:
                        self.udp.sendto(data, self.vehicle)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.udp.close()
        os.close(self.master_fd)


@pytest.fixture
def serial_link() -> Iterator[tuple[SitlServer, PtyBridge, Connection]]:
    bridge = PtyBridge().start()
    sim = make_simulation(seed=1)
    server = SitlServer(ServerConfig(udp_target=bridge.address, speedup=1.0, seed=1), sim=sim)
    server.start()
    conn = Connection(bridge.slave_path, baud=115200)
    try:
        yield server, bridge, conn
    finally:
        conn.close()
        server.stop()
        server.close()
        bridge.close()


def test_a_serial_device_path_carries_discovery_telemetry_and_verified_writes(
        serial_link: tuple[SitlServer, PtyBridge, Connection]) -> None:
    server, bridge, conn = serial_link
    vehicle = conn.wait_vehicle(10.0)
    assert (vehicle.system_id, vehicle.component_id) == (1, 1)
    seen: set[str] = set()
    conn.add_listener(lambda m: seen.add(m.get_type()))
    for _ in range(50):  # the heartbeat is 1 Hz: wait for one (up to 5 s on a loaded machine)
        conn.pump(0.1)
        if {"HEARTBEAT", "ATTITUDE"} <= seen:
            break
    assert {"HEARTBEAT", "ATTITUDE"} <= seen, seen
    pio = ParamIO(conn, timeout_s=2.0)
    assert pio.read("RC2_TRIM") == pytest.approx(1500.0)
    assert pio.write("SAS_KQ", 0.07) == pytest.approx(0.07, rel=1e-6)
    assert server.sim.gains[1] == pytest.approx(0.07, rel=1e-6)
    assert bridge.from_serial > 0 and bridge.to_serial > 0
