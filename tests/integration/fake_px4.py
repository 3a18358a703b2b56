"""A fake PX4 SITL (simulator_mavlink) client, written from the documented HIL messages.

PX4's side per the MAVLink common message definitions and the project's px4-sitl notes: PX4 is
the TCP client of the simulator on port 4560; it reads HIL_SENSOR (lock-step on its
``time_usec``), HIL_GPS and HEARTBEAT, and answers each HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS carrying the same ``time_usec``; controls all zero and mode without the
armed bit (128) while disarmed; flags = 1 (lock-step). Parsing and packing go through
pymavlink — an implementation independent of the server's own MAVLink framing.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

ARMED = 128
CUSTOM_MODE_FLAG = 1


def controls(elevator: float = 0.0, aileron: float = 0.0, rudder: float = 0.0,
             throttle: float = 0.0) -> list[float]:
    """controls[16] as PX4's plane airframe 1030 outputs them: [2] rudder, [4] throttle,
    [5]/[6] left/right aileron (roll right: −1/+1), [7] elevator (+ nose up)."""
    c = [0.0] * 16
    c[2], c[4], c[5], c[6], c[7] = rudder, throttle, -aileron, aileron, elevator
    return c


@dataclass
class FakePx4:
    """The firmware side of one TCP connection to the HIL server."""

    server: tuple[str, int]
    timeout_s: float = 5.0
    sock: socket.socket = field(init=False)
    mav: Any = field(init=False)
    pending: list[Any] = field(default_factory=list)
    received: list[Any] = field(default_factory=list)
    keep: bool = True

    def __post_init__(self) -> None:
        deadline = time.monotonic() + self.timeout_s
        while True:  # PX4 retries the connect until the simulator listens
            try:
                self.sock = socket.create_connection(self.server, timeout=self.timeout_s)
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = False

    def next_message(self, msg_type: str | None = None,
                     timeout_s: float | None = None) -> Any | None:
        """The next message (of ``msg_type`` if given), or None after the timeout."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            while self.pending:
                msg = self.pending.pop(0)
                if self.keep:
                    self.received.append(msg)
                if msg_type is None or msg.get_type() == msg_type:
                    return msg
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                return None
            if not data:
                raise ConnectionError("server closed the connection")
            self.pending.extend(self.mav.parse_buffer(data) or [])

    def answer(self, sensor: Any, ctrl: list[float], armed: bool = False,
               time_usec: int | None = None) -> None:
        """Send HIL_ACTUATOR_CONTROLS for ``sensor`` (its time_usec unless given)."""
        mode = CUSTOM_MODE_FLAG | (ARMED if armed else 0)
        t = sensor.time_usec if time_usec is None else time_usec
        msg = self.mav.hil_actuator_controls_encode(t, ctrl, mode, 1)
        self.sock.sendall(msg.pack(self.mav))

    def fly(self, steps: int, ctrl: list[float], armed: bool = False) -> Any:
        """Lock-step: answer ``steps`` HIL_SENSORs with constant controls; the last one."""
        sensor = None
        for _ in range(steps):
            sensor = self.next_message("HIL_SENSOR")
            if sensor is None:
                raise TimeoutError("no HIL_SENSOR from the server")
            self.answer(sensor, ctrl, armed)
        return sensor

    def close(self) -> None:
        """Drop the connection (PX4 exiting)."""
        self.sock.close()
