"""A fake ArduPilot SITL JSON client, written from ArduPilot's documented packet format.

ArduPilot's side of libraries/SITL/examples/JSON/readme.md (and the project's notes): an
unbound UDP socket sends ``uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[N]``
(little endian; magic 18458 with 16 channels or 29569 with 32) to the physics host's port and
waits for a reply: a JSON object between newlines. The reply is parsed the way ArduPilot does
in spirit (the last complete line between newlines) and checked for the mandatory keys.
frame_count rises by one per accepted answer; with no answer the same frame is re-sent.
Written independently of sitl_bridge (no import from it).
"""

from __future__ import annotations

import json
import socket
import struct
from dataclasses import dataclass, field
from typing import Any

MAGIC_16 = 18458
MAGIC_32 = 29569
REQUIRED_KEYS = ("timestamp", "imu", "velocity")


def servo_packet(frame_count: int, pwm: list[int], frame_rate: int = 400) -> bytes:
    """The bytes ArduPilot sends: 16 channels (40 bytes) or 32 channels (72 bytes)."""
    if len(pwm) == 16:
        return struct.pack("<HHI16H", MAGIC_16, frame_rate, frame_count, *pwm)
    if len(pwm) == 32:
        return struct.pack("<HHI32H", MAGIC_32, frame_rate, frame_count, *pwm)
    raise ValueError(f"ArduPilot sends 16 or 32 channels, not {len(pwm)}")


def parse_reply(data: bytes) -> dict[str, Any]:
    """The state in a reply: the last complete newline-terminated line, as JSON.

    Raises ValueError when the datagram has no complete line or a mandatory key is missing
    (timestamp, imu.gyro, imu.accel_body, velocity, and attitude or quaternion).
    """
    text = data.decode()
    lines = [ln for ln in text.split("\n") if ln.strip()]
    if not text.endswith("\n") or not lines:
        raise ValueError(f"reply is not newline-terminated JSON: {text[:60]!r}")
    state: dict[str, Any] = json.loads(lines[-1])
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing or "gyro" not in state["imu"] or "accel_body" not in state["imu"]:
        raise ValueError(f"reply lacks mandatory keys {missing}: {sorted(state)}")
    if "attitude" not in state and "quaternion" not in state:
        raise ValueError("reply has neither attitude nor quaternion")
    for key, want in (("timestamp", state["timestamp"]), ("gyro", state["imu"]["gyro"]),
                      ("accel_body", state["imu"]["accel_body"]),
                      ("velocity", state["velocity"])):
        if substring_value(lines[-1], key) != want:  # a key hidden inside an earlier one
            raise ValueError(f"substring search finds another {key!r} than the JSON does")
    return state


def substring_value(text: str, key: str) -> list[float] | float:
    """A value read the way ArduPilot's parser reads it: the first occurrence of ``key`` found
    by substring search, the value starting two characters after it (past ``":``)."""
    i = text.find(key)
    if i < 0:
        raise ValueError(f"key {key!r} not found")
    rest = text[i + len(key) + 2:]
    if rest.startswith("["):
        return [float(v) for v in rest[1:rest.index("]")].split(",")]
    end = min((j for j in (rest.find(","), rest.find("}")) if j >= 0), default=len(rest))
    return float(rest[:end])


def neutral_pwm(channels: int = 16, throttle: int = 1000) -> list[int]:
    """ArduPlane's outputs with sticks centred: 1500 on ch1, 2, 4; throttle on ch3; 0 elsewhere."""
    pwm = [0] * channels
    pwm[0], pwm[1], pwm[2], pwm[3] = 1500, 1500, throttle, 1500
    return pwm


@dataclass
class FakeArduPilot:
    """The firmware side: sends frames to ``server`` and waits for each answer."""

    server: tuple[str, int]
    timeout_s: float = 2.0
    frame_count: int = 0
    sock: socket.socket = field(init=False)
    replies: int = 0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))  # ArduPilot: one ephemeral port for the whole run
        self.sock.settimeout(self.timeout_s)

    def exchange(self, pwm: list[int], frame_count: int | None = None,
                 timeout_s: float | None = None) -> dict[str, Any] | None:
        """Send one frame (``frame_count`` or the current count) and return the parsed reply
        (None on timeout). The count advances only when an answer arrives."""
        count = self.frame_count if frame_count is None else frame_count
        self.sock.sendto(servo_packet(count, pwm), self.server)
        raw = self.receive(timeout_s)
        if raw is None:
            return None
        self.replies += 1
        self.frame_count = count + 1
        return parse_reply(raw)

    def receive(self, timeout_s: float | None = None) -> bytes | None:
        """One datagram from the server, or None after the timeout."""
        self.sock.settimeout(self.timeout_s if timeout_s is None else timeout_s)
        try:
            data, _ = self.sock.recvfrom(4096)
        except TimeoutError:
            return None
        return data

    def fly(self, frames: int, pwm: list[int]) -> dict[str, Any]:
        """Lock-step: ``frames`` frames with constant outputs; the last state."""
        state: dict[str, Any] | None = None
        packet = struct.Struct("<HHI16H" if len(pwm) == 16 else "<HHI32H")
        magic = MAGIC_16 if len(pwm) == 16 else MAGIC_32
        sock, server = self.sock, self.server
        sock.settimeout(self.timeout_s)
        raw = b""
        for _ in range(frames):
            sock.sendto(packet.pack(magic, 400, self.frame_count, *pwm), server)
            raw, _ = sock.recvfrom(4096)
            self.frame_count += 1
        self.replies += frames
        state = parse_reply(raw)
        return state

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
