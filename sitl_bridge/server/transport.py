"""Transports of the MAVLink endpoint: one UDP channel and TCP client channels.

A *channel* has one outgoing MAVLink state (sequence number, signing timestamp) and one or more
peers. The UDP channel sends to its target (default 127.0.0.1:14550) and to every address that
has spoken to it in the last :data:`PEER_TIMEOUT_S` seconds ("answer whoever speaks"). Each peer
has its own parser, so interleaved partial frames from different peers never mix. Sockets are
non-blocking; a full socket buffer drops the message (counted), except that in lock-step mode
the server waits for TCP clients to drain (back-pressure).

The signing is :mod:`sitl_bridge.server.signing`, the framing (frame scanner, fast packing)
:mod:`sitl_bridge.server.framing`; their public names are importable from here too.
"""

from __future__ import annotations

import errno
import socket
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.server.framing import FrameScanner, frame_values, new_mav
from sitl_bridge.server.signing import PROTECTED_MSG_IDS, Signing, signing_timestamp_now

__all__ = ["Signing", "Peer", "Channel", "UdpChannel", "TcpChannel", "TcpListener",
           "PROTECTED_MSG_IDS", "PEER_TIMEOUT_S",
           # re-exported from signing and framing
           "signing_timestamp_now", "FrameScanner", "frame_values"]

PEER_TIMEOUT_S = 10.0
TCP_HIGH_WATER = 64 * 1024
TCP_SNDBUF = 128 * 1024
TCP_DROP_LIMIT = 512 * 1024
UDP_MAX_DATAGRAM = 65535


class Peer:
    """One remote endpoint: its frame scanner and when it last spoke."""

    def __init__(self, signing: Signing, label: str) -> None:
        parser = new_mav()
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


_NEEDS_PACK: set[int] = set()


class Channel:
    """Outgoing MAVLink state shared by the peers of one link."""

    def __init__(self, signing: Signing, link_id: int) -> None:
        self.mav = new_mav()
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
