"""A thin pymavlink ground-station client for tests and benchmarks of the endpoint.

Not the ground station (that is groundtune.link): just enough to listen on a loopback UDP port
(``udpin``), collect messages with the receive time, and send requests.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

if TYPE_CHECKING:
    from sitl_bridge.server.server import SitlServer

__all__ = ["UdpClient", "serving"]


class UdpClient:
    """A pymavlink ``udpin`` connection on 127.0.0.1 (port 0: any free port).

    Parameters
    ----------
    port : int
        Local port; 0 picks a free one (see :attr:`port`).
    signing_key : bytes, optional
        Sign outgoing messages with this key.
    source_system : int
        Our system id (255 = ground station).
    """

    def __init__(self, port: int = 0, signing_key: bytes | None = None,
                 source_system: int = 255) -> None:
        self.conn: Any = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=source_system, source_component=190,
            dialect="ardupilotmega")
        self.conn.port.setsockopt(mavutil.socket.SOL_SOCKET, mavutil.socket.SO_RCVBUF, 1 << 22)
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)

    @property
    def port(self) -> int:
        """The local UDP port."""
        return int(self.conn.port.getsockname()[1])

    @property
    def mav(self) -> Any:
        """The pymavlink MAVLink object (``mav.param_set_send`` and friends)."""
        return self.conn.mav

    def recv(self, timeout_s: float = 0.1) -> Any:
        """Next message or None after ``timeout_s``."""
        return self.conn.recv_match(blocking=True, timeout=timeout_s)

    def wait(self, pred: Callable[[Any], bool], timeout_s: float = 3.0) -> Any:
        """First message for which ``pred`` holds, or None after ``timeout_s`` (wall)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.recv(min(left, 0.1))
            if msg is not None and pred(msg):
                return msg
        return None

    def wait_type(self, mtype: str, timeout_s: float = 3.0,
                  pred: Callable[[Any], bool] | None = None) -> Any:
        """First message of type ``mtype`` (and matching ``pred``), or None."""
        return self.wait(lambda m: m.get_type() == mtype and (pred is None or pred(m)),
                         timeout_s)

    def collect(self, duration_s: float) -> list[Any]:
        """Every message received during ``duration_s`` (wall)."""
        out: list[Any] = []
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            msg = self.recv(0.05)
            if msg is not None:
                out.append(msg)
        return out

    def drain(self) -> int:
        """Discard what is queued; returns the number of messages discarded."""
        n = 0
        while self.conn.recv_match(blocking=False) is not None:
            n += 1
        return n

    def command_long(self, command: int, *params: float) -> None:
        """Send COMMAND_LONG to system 1, component 1 (params padded to 7 with 0)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, 0, *p)

    def set_interval(self, msg_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL (rate 0: default, < 0: disable)."""
        interval = 1e6 / rate_hz if rate_hz > 0 else (0.0 if rate_hz == 0 else -1.0)
        self.command_long(511, float(msg_id), interval)

    def close(self) -> None:
        """Close the socket."""
        self.conn.close()


@contextmanager
def serving(client: UdpClient, *, speedup: float = 10.0, seed: int = 0, standin: bool = False,
            signing_key: bytes | None = None, tcp: bool = False,
            params_file: Path | None = None) -> Iterator[SitlServer]:
    """Run a SitlServer in a thread, sending UDP to ``client``; stopped and closed on exit."""
    from sitl_bridge.server.server import ServerConfig, SitlServer, make_simulation

    config = ServerConfig(udp_target=("127.0.0.1", client.port), speedup=speedup, seed=seed,
                          signing_key=signing_key, tcp=("127.0.0.1", 0) if tcp else None,
                          params_file=params_file)
    server = SitlServer(config, sim=make_simulation(seed=seed, standin=standin))
    server.start()
    try:
        yield server
    finally:
        server.stop()
        server.close()
