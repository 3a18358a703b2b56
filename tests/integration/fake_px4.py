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


class LeanFakePx4:
    """A cheaper fake PX4 for the benchmark: its own MAVLink 2 framing, no message objects.

    From the MAVLink 2 frame format (0xFD, len, incompat, compat, seq, sys, comp, msgid[3],
    payload, CRC-16/MCRF4XX over header+payload+crc_extra): it scans the stream for HIL_SENSOR
    frames, reads their time_usec (the payload's first 8 bytes), and answers each with a
    HIL_ACTUATOR_CONTROLS frame built from a struct. CRCs are checked on what it reads.
    """

    def __init__(self, server: tuple[str, int], timeout_s: float = 5.0) -> None:
        import struct

        from fastcrc.crc16 import mcrf4xx

        self._struct, self._crc = struct, mcrf4xx
        self.sock = socket.create_connection(server, timeout=timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = b""
        self._seq = 0
        self._extra = {m: mavlink.mavlink_map[m].crc_extra for m in mavlink.mavlink_map}
        self._act = struct.Struct("<QQ16fB")  # wire order: time_usec, flags, controls, mode
        self.sensors = 0

    def next_sensor_time(self) -> int:
        """time_usec of the next HIL_SENSOR (other frames skipped, CRC checked)."""
        unpack_t = self._struct.Struct("<Q").unpack_from
        while True:
            buf, i = self._buf, 0
            while len(buf) - i >= 12:
                if buf[i] != 0xFD:
                    i += 1
                    continue
                length = buf[i + 1]
                total = 12 + length + (13 if buf[i + 2] & 1 else 0)
                if len(buf) - i < total:
                    break
                msg_id = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
                crc = buf[i + 10 + length] | buf[i + 11 + length] << 8
                body = buf[i + 1:i + 10 + length]
                if self._crc(body + bytes((self._extra[msg_id],))) != crc:
                    raise ValueError(f"bad CRC on message {msg_id}")
                payload = buf[i + 10:i + 10 + length]
                i += total
                if msg_id == 107:  # HIL_SENSOR
                    self._buf = buf[i:]
                    self.sensors += 1
                    return int(unpack_t(payload.ljust(8, b"\0"))[0])
            self._buf = buf[i:]
            data = self.sock.recv(65536)
            if not data:
                raise ConnectionError("server closed the connection")
            self._buf += data

    def answer(self, time_usec: int, ctrl: list[float], armed: bool = False) -> None:
        """HIL_ACTUATOR_CONTROLS for ``time_usec``."""
        payload = self._act.pack(time_usec, 1, *ctrl, CUSTOM_MODE_FLAG | (ARMED if armed else 0))
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        head = bytes((0xFD, n, 0, 0, self._seq, 1, 1, 93, 0, 0))
        self._seq = (self._seq + 1) & 0xFF
        frame = head + payload[:n]
        crc = self._crc(frame[1:] + bytes((self._extra[93],)))
        self.sock.sendall(frame + self._struct.pack("<H", crc))

    def fly(self, steps: int, ctrl: list[float], armed: bool = False) -> int:
        """Lock-step ``steps`` answers; the last time_usec answered."""
        t = 0
        for _ in range(steps):
            t = self.next_sensor_time()
            self.answer(t, ctrl, armed)
        return t

    def close(self) -> None:
        """Drop the connection."""
        self.sock.close()
