"""A ground station that fell behind (a loaded machine) still confirms the write whose echo is
waiting in its socket: a parameter timeout is judged only after what is waiting was read.

The vehicle here is a raw UDP socket: it answers the PARAM_SET with a burst of telemetry and then
the echo. The ground station is stalled (a listener that blocks) from the first telemetry message
until the vehicle has sent everything and the single try's timeout has passed, so that the echo
is in the socket, behind the burst, when the timer comes due.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from groundtune.link._mav import mavlink, new_codec
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.session.builtin_sitl import free_udp_port

pytestmark = pytest.mark.integration

TIMEOUT_S = 0.2
BURST = 300  # telemetry messages between the PARAM_SET and its echo


class BurstVehicle:
    """Heartbeats until spoken to; answers a PARAM_SET with BURST ATTITUDEs, then the echo."""

    def __init__(self, gcs_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.gcs = ("127.0.0.1", gcs_port)
        self.codec = new_codec(1, 1)
        self.sent_all = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self, msg: Any) -> None:
        self.sock.sendto(bytes(msg.pack(self.codec)), self.gcs)

    def _run(self) -> None:
        parser = new_codec(1, 1)
        while not self._stop.is_set():
            self._send(self.codec.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING,
                                                   mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "PARAM_SET" and not self.sent_all.is_set():
                    self._answer(msg)

    def _answer(self, msg: Any) -> None:
        for i in range(BURST):
            self._send(self.codec.attitude_encode(i, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0))
        self._send(self.codec.param_value_encode(msg.param_id.encode(), msg.param_value,
                                                 msg.param_type, 1, 0))
        self.sent_all.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


@pytest.fixture
def behind() -> Iterator[tuple[Connection, BurstVehicle]]:
    port = free_udp_port()
    conn = Connection(f"udpin:127.0.0.1:{port}")
    vehicle = BurstVehicle(port)
    try:
        conn.wait_vehicle(timeout_s=10.0)
        yield conn, vehicle
    finally:
        vehicle.close()
        conn.close()


def test_an_echo_queued_behind_telemetry_confirms_the_write(
        behind: tuple[Connection, BurstVehicle]) -> None:
    conn, vehicle = behind
    stalls: list[float] = []

    def stall(msg: Any) -> None:  # the station descheduled at the first message of the burst
        if msg.get_type() == "ATTITUDE" and not stalls:
            t0 = time.monotonic()
            assert vehicle.sent_all.wait(10.0)
            time.sleep(1.5 * TIMEOUT_S)  # the try's timer is due while the echo waits unread
            stalls.append(time.monotonic() - t0)

    conn.add_listener(stall)
    io = ParamIO(conn, "c_cast", timeout_s=TIMEOUT_S, tries=1)
    assert io.write("SAS_KQ", 0.0625) == pytest.approx(0.0625)
    assert stalls and stalls[0] > TIMEOUT_S
