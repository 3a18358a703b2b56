"""Transports of the MAVLink endpoint: one UDP channel and TCP client channels.

A *channel* has one outgoing MAVLink state (sequence number, signing timestamp) and one or more
peers. The UDP channel sends to its target (default 127.0.0.1:14550) and to every address that
has spoken to it in the last :data:`PEER_TIMEOUT_S` seconds ("answer whoever speaks"). Each peer
has its own parser, so interleaved partial frames from different peers never mix. Sockets are
non-blocking; a full socket buffer drops the message (counted), except that in lock-step mode
the server waits for TCP clients to drain (back-pressure).
"""

from __future__ import annotations

import errno
import re
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from fastcrc.crc16 import mcrf4xx  # a dependency of pymavlink ≥ 2.4.4x
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["Signing", "Peer", "Channel", "UdpChannel", "TcpChannel", "TcpListener",
           "PROTECTED_MSG_IDS", "PEER_TIMEOUT_S"]

PEER_TIMEOUT_S = 10.0
TCP_HIGH_WATER = 64 * 1024
TCP_SNDBUF = 128 * 1024
TCP_DROP_LIMIT = 512 * 1024
UDP_MAX_DATAGRAM = 65535

#: Messages refused unless correctly signed (when signing is on).
PROTECTED_MSG_IDS = frozenset({
    mavlink.MAVLINK_MSG_ID_PARAM_SET, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT, mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL,
    mavlink.MAVLINK_MSG_ID_SETUP_SIGNING, mavlink.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE,
    mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAVLINK_MSG_ID_PARAM_EXT_SET,
})

# 10 µs units since 2015-01-01 (MAVLink 2 signing timestamp)
_SIGNING_EPOCH_UNIX_S = 1420070400


def signing_timestamp_now() -> int:
    """Current MAVLink 2 signing timestamp (10 µs since 2015-01-01 UTC)."""
    return int((time.time() - _SIGNING_EPOCH_UNIX_S) * 100_000)


@dataclass
class Signing:
    """Optional MAVLink 2 signing: the 32-byte key and the count of refused messages."""

    key: bytes | None = None
    rejected: int = 0
    rejected_by_id: dict[int, int] = field(default_factory=dict)
    verified: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def allow_unsigned(self, _mav: mavlink.MAVLink, msg_id: int) -> bool:
        """pymavlink callback: accept unsigned/badly signed frames except the protected ones."""
        if msg_id in PROTECTED_MSG_IDS:
            self.rejected += 1
            self.rejected_by_id[msg_id] = self.rejected_by_id.get(msg_id, 0) + 1
            return False
        return True

    def fresh(self, msg: mavlink.MAVLink_message) -> bool:
        """False for a signed message not newer than the last one verified on its stream.

        Each peer has its own parser, whose replay check only knows that peer's traffic: a
        signed frame captured from the ground station and sent again from another address
        would pass it. This check shares the verified timestamps of every stream (link id,
        system, component) across peers; a stale one is refused and counted.
        """
        if self.key is None or not msg.get_signed():
            return True
        stamp = int.from_bytes(bytes(msg.get_msgbuf()[-12:-6]), "little")
        stream = (msg.get_link_id() or 0, msg.get_srcSystem(), msg.get_srcComponent())
        if stamp <= self.verified.get(stream, -1):
            self.rejected += 1
            self.rejected_by_id[msg.get_msgId()] = self.rejected_by_id.get(msg.get_msgId(), 0) + 1
            return False
        self.verified[stream] = stamp
        return True

    def configure_parser(self, mav: mavlink.MAVLink) -> None:
        """Make ``mav`` verify incoming signatures (no-op without a key)."""
        if self.key is not None:
            mav.signing.secret_key = self.key
            mav.signing.timestamp = signing_timestamp_now()
            mav.signing.allow_unsigned_callback = self.allow_unsigned
            mav.signing.sign_outgoing = False

    def configure_sender(self, mav: mavlink.MAVLink, link_id: int) -> None:
        """Make ``mav`` sign what it packs (no-op without a key)."""
        if self.key is not None:
            mav.signing.secret_key = self.key
            mav.signing.timestamp = signing_timestamp_now()
            mav.signing.link_id = link_id
            mav.signing.sign_outgoing = True


def _new_mav() -> mavlink.MAVLink:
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


class Peer:
    """One remote endpoint: its frame scanner and when it last spoke."""

    def __init__(self, signing: Signing, label: str) -> None:
        parser = _new_mav()
        signing.configure_parser(parser)
        self._signing = signing
        self.scanner = FrameScanner(parser)
        self.label = label
        self.last_seen = time.monotonic()

    @property
    def parse_errors(self) -> int:
        """Unparsable stretches of input so far."""
        return self.scanner.errors

    def feed(self, data: bytes, *, datagram: bool) -> list[mavlink.MAVLink_message]:
        """Decode bytes; bad frames are counted and dropped, never raised."""
        self.last_seen = time.monotonic()
        return [m for m in self.scanner.feed(data, datagram=datagram) if self._signing.fresh(m)]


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
_NEEDS_PACK: set[int] = set()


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


class Channel:
    """Outgoing MAVLink state shared by the peers of one link."""

    def __init__(self, signing: Signing, link_id: int) -> None:
        self.mav = _new_mav()
        signing.configure_sender(self.mav, link_id)
        self._signed = signing.key is not None
        self.dropped = 0
        self.sent = 0

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """Pack with this channel's sequence number (and signature)."""
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg: mavlink.MAVLink_message) -> None:
        """Pack and send to every peer of the channel."""
        self.write(self.pack(msg))

    def send_values(self, msg_id: int, values: tuple[object, ...]) -> None:
        """Send a message given as field values (fast path when the link is unsigned)."""
        if self._signed or msg_id in _NEEDS_PACK:
            self.send(mavlink.mavlink_map[msg_id](*values))
            return
        try:
            buf = frame_values(msg_id, values, self.mav.seq)
        except ValueError:  # numeric arrays (e.g. ACTUATOR_OUTPUT_STATUS): pymavlink's pack
            _NEEDS_PACK.add(msg_id)
            self.send(mavlink.mavlink_map[msg_id](*values))
            return
        self.mav.seq = (self.mav.seq + 1) % 256
        self.write(buf)

    def write(self, buf: bytes) -> None:
        """Send one packed frame to every peer of the channel."""
        raise NotImplementedError

    def backlogged(self) -> bool:
        """True when the peer is not keeping up (lock-step waits)."""
        return False


class UdpChannel(Channel):
    """The UDP link: bound locally, sends to a target and to whoever speaks."""

    def __init__(self, signing: Signing, bind: tuple[str, int],
                 target: tuple[str, int] | None) -> None:
        super().__init__(signing, link_id=0)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.target = target
        self.peers: dict[tuple[str, int], Peer] = {}
        self._signing = signing
        self._dest: list[tuple[str, int]] = []
        self._dest_time = -1.0
        self._forgotten_errors = 0

    @property
    def address(self) -> tuple[str, int]:
        """Local (host, port)."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def destinations(self) -> list[tuple[str, int]]:
        """Target plus the peers heard within PEER_TIMEOUT_S."""
        now = time.monotonic()
        out = [self.target] if self.target is not None else []
        out += [a for a, p in self.peers.items()
                if now - p.last_seen < PEER_TIMEOUT_S and a != self.target]
        return out

    def write(self, buf: bytes) -> None:
        now = time.monotonic()
        if now - self._dest_time > 0.05:
            self._dest, self._dest_time = self.destinations(), now
        for dest in self._dest:
            try:
                self.sock.sendto(buf, dest)
                self.sent += 1
            except (BlockingIOError, InterruptedError):
                self.dropped += 1
            except OSError as err:  # ECONNREFUSED from an earlier ICMP, ENOBUFS, ...
                if err.errno not in (errno.ECONNREFUSED, errno.ENOBUFS, errno.EAGAIN):
                    raise
                self.dropped += 1

    def receive(self, max_datagrams: int,
                handle: Callable[[Peer, list[mavlink.MAVLink_message]], None]) -> int:
        """Read up to ``max_datagrams``; returns the number read."""
        count = 0
        while count < max_datagrams:
            try:
                data, addr = self.sock.recvfrom(UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNREFUSED reported for an earlier send
                continue
            count += 1
            key = (str(addr[0]), int(addr[1]))
            peer = self.peers.get(key)
            if peer is None:
                self._forget_stale()
                peer = self.peers[key] = Peer(self._signing, f"udp:{key[0]}:{key[1]}")
                self._dest_time = -1.0  # answer the new peer from now on
            handle(peer, peer.feed(data, datagram=True))
        return count

    def _forget_stale(self) -> None:
        now = time.monotonic()
        stale = [a for a, p in self.peers.items() if now - p.last_seen > PEER_TIMEOUT_S]
        if len(self.peers) - len(stale) > 64:  # a flood of spoofed sources: keep the freshest
            stale = [a for a, _ in sorted(self.peers.items(), key=lambda kv: kv[1].last_seen)][:-32]
        for addr in stale:
            self._forgotten_errors += self.peers.pop(addr).parse_errors

    def parse_errors(self) -> int:
        """Unparsable input stretches so far (forgotten peers included)."""
        return self._forgotten_errors + sum(p.parse_errors for p in list(self.peers.values()))

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class TcpChannel(Channel):
    """One accepted TCP client."""

    def __init__(self, signing: Signing, sock: socket.socket, addr: tuple[str, int],
                 link_id: int) -> None:
        super().__init__(signing, link_id)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # bounded kernel buffering: a slow client sees fresh telemetry, lock-step waits sooner
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, TCP_SNDBUF)
        self.sock = sock
        self.peer = Peer(signing, f"tcp:{addr[0]}:{addr[1]}")
        self.out = bytearray()
        self.closed = False

    def write(self, buf: bytes) -> None:
        if self.closed:
            return
        if len(self.out) > TCP_DROP_LIMIT:
            self.dropped += 1
            return
        self.out += buf
        self.sent += 1

    def flush(self) -> None:
        """Write what the socket accepts now."""
        while self.out and not self.closed:
            try:
                n = self.sock.send(self.out)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.close()
                return
            del self.out[:n]

    def backlogged(self) -> bool:
        return len(self.out) > TCP_HIGH_WATER

    def receive(self, handle: Callable[[Peer, list[mavlink.MAVLink_message]], None]) -> None:
        """Read what is available (up to 64 KiB)."""
        try:
            data = self.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.close()
            return
        if not data:
            self.close()
            return
        handle(self.peer, self.peer.feed(data, datagram=False))

    def close(self) -> None:
        """Close the connection."""
        if not self.closed:
            self.closed = True
            self.sock.close()


class TcpListener:
    """Listening TCP socket (127.0.0.1 unless told otherwise)."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(8)
        self.sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        """Local (host, port)."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def accept(self) -> tuple[socket.socket, tuple[str, int]] | None:
        """One pending connection, or None."""
        try:
            sock, addr = self.sock.accept()
        except (BlockingIOError, InterruptedError):
            return None
        return sock, (str(addr[0]), int(addr[1]))

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
