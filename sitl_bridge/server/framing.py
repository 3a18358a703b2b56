"""MAVLink framing of the SITL endpoint, in both directions, without sockets.

- :class:`FrameScanner`: a byte-level resynchronising frame scanner around ``mav.decode``
  (good frames after garbage are kept; a datagram's incomplete tail is dropped and counted).
- :func:`frame_values`: an unsigned MAVLink 2 frame packed from field values without building a
  pymavlink message (the telemetry streams' hot path).
- :func:`new_mav`: a robust-parsing pymavlink state (system 1, component 1).
"""

from __future__ import annotations

import re
import struct

from fastcrc.crc16 import mcrf4xx  # a dependency of pymavlink ≥ 2.4.4x
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["FrameScanner", "frame_values", "new_mav", "MAX_PENDING"]


def new_mav() -> mavlink.MAVLink:
    """A pymavlink state (system 1, component 1) that parses robustly."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    return mav


_MAGIC = re.compile(rb"[\xfd\xfe]")
MAX_PENDING = 280  # longest MAVLink 2 frame (signed, 255-byte payload)


class FrameScanner:
    """Byte-level resynchronising MAVLink frame scanner around ``mav.decode``.

    pymavlink's own robust parser drops a whole bogus frame (up to 280 bytes) when a random
    0xFD starts one, losing good frames behind it. This scanner tries every magic byte and moves
    on by one byte when a candidate frame fails its CRC, so good frames after garbage are kept.
    A frame with a valid CRC but a refused signature is skipped whole.
    """

    def __init__(self, mav: mavlink.MAVLink) -> None:
        self.mav = mav
        self.pending = bytearray()
        self.errors = 0

    def feed(self, data: bytes, *, datagram: bool) -> list[mavlink.MAVLink_message]:
        """Frames decoded from ``data``; a datagram's incomplete tail is dropped (counted)."""
        buf = bytes(data) if datagram else bytes(self.pending) + bytes(data)
        out: list[mavlink.MAVLink_message] = []
        i, n = 0, len(buf)
        while i < n:
            if buf[i] not in (0xFD, 0xFE):
                found = _MAGIC.search(buf, i)
                self.errors += 1
                if found is None:
                    i = n
                    break
                i = found.start()
                continue
            total = self._frame_length(buf, i)
            if total == 0:
                self.errors += 1
                i += 1
                continue
            if total is None or n - i < total:
                break
            i = self._decode_at(buf, i, total, out)
        rest = buf[i:]
        if datagram:
            self.errors += 1 if rest else 0
            self.pending = bytearray()
        else:
            self.pending = bytearray(rest[-MAX_PENDING:])
        return out

    @staticmethod
    def _frame_length(buf: bytes, i: int) -> int | None:
        """Length of the frame starting at ``i``; 0 if the header is implausible, None if short.

        Plausible: known incompat flags, a message id of the dialect, and a payload no longer
        than that message's (so random bytes rarely make the scanner wait for more data).
        """
        v2 = buf[i] == 0xFD
        if len(buf) - i < (10 if v2 else 6):
            return None
        length = buf[i + 1]
        if v2:
            if buf[i + 2] & ~0x01:
                return 0
            msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        else:
            msg_id = buf[i + 5]
        msgtype = mavlink.mavlink_map.get(msg_id)
        if msgtype is None or length > msgtype.unpacker.size:
            return 0
        if v2:
            return 10 + length + 2 + (13 if buf[i + 2] & 0x01 else 0)
        return 6 + length + 2

    def _decode_at(self, buf: bytes, i: int, total: int,
                   out: list[mavlink.MAVLink_message]) -> int:
        try:
            out.append(self.mav.decode(bytearray(buf[i:i + total])))
        except mavlink.MAVError as err:
            if "signature" in str(err).lower():
                return i + total  # well-formed, refused by signing (counted there)
            self.errors += 1
            return i + 1
        except Exception:  # noqa: BLE001 - a hostile peer must never stop the vehicle
            self.errors += 1
            return i + 1
        return i + total


class _WireType:
    """Struct, field order and CRC extra of one message type, for :func:`frame_values`."""

    def __init__(self, msg_id: int) -> None:
        cls = mavlink.mavlink_map[msg_id]
        self.struct = cls.unpacker
        self.order = [cls.fieldnames.index(n) for n in cls.ordered_fieldnames]
        self.crc_extra = bytes([cls.crc_extra])
        self.id_bytes = struct.pack("<I", msg_id)[:3]
        if any(n > 0 and not cls.fieldtypes[cls.fieldnames.index(f)].startswith("char")
               for f, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)):
            raise ValueError(f"message {msg_id} has numeric arrays: use pymavlink's pack")


_WIRE: dict[int, _WireType] = {}


def frame_values(msg_id: int, values: tuple[object, ...], seq: int, sys_id: int = 1,
                 comp_id: int = 1) -> bytes:
    """Unsigned MAVLink 2 frame of ``values`` (pymavlink ``fieldnames`` order), like pymavlink's
    pack but without building a message object (the streams' hot path)."""
    wire = _WIRE.get(msg_id)
    if wire is None:
        wire = _WIRE[msg_id] = _WireType(msg_id)
    payload: bytes = wire.struct.pack(*[values[i] for i in wire.order])
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    frame = bytes((0xFD, plen, 0, 0, seq, sys_id, comp_id)) + wire.id_bytes + payload[:plen]
    crc: int = mcrf4xx(frame[1:] + wire.crc_extra)
    return frame + struct.pack("<H", crc)
