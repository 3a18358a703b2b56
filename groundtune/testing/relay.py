"""A seeded, bounded, fault-injecting UDP relay for tests (loopback only).

::

    ground station  <-->  FaultRelay (one socket, 127.0.0.1:PORT)  <-->  target (vehicle)

Datagrams from the target go to the last other peer heard (the ground station); all others go
to the target. Each direction has its own :class:`Faults`: drop, duplicate, corrupt (one byte
flipped), delay (uniform in ``delay_s``), reorder (a packet held back ``reorder_s`` more, so that
later ones overtake it) and cuts (every packet dropped during ``(start, duration)`` spans, in
seconds since :meth:`FaultRelay.start`). A bandwidth limit (``bandwidth_bytes_s``) makes a
direction behave like a radio: datagrams leave one after another at that many bytes per second
(a bucket of ``queue_bytes``: what arrives while it is full is dropped, counted as
``overflow``). All draws come from one seeded RNG per direction. The
relay stops by itself after ``max_packets`` datagrams or ``max_lifetime_s``.

The relay must lose only what its faults say: its one socket takes the whole downlink (about
1 700 datagrams a wall second from a SITL at 5x), so it asks for a large receive buffer
(:data:`RECEIVE_BUFFER_BYTES`); datagrams the kernel still dropped in front of it (the relay's
thread not scheduled in time on a loaded machine) are counted in :attr:`FaultRelay.socket_drops`
(Linux ``SO_RXQ_OVFL``; 0 where unavailable), in neither direction's counters.
"""

from __future__ import annotations

import heapq
import random
import selectors
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from types import TracebackType

__all__ = ["Faults", "RelayStats", "FaultRelay"]

Address = tuple[str, int]

RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if sys.platform.startswith("linux") else None)
_CMSG_SPACE = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0


@dataclass(frozen=True)
class Faults:
    """Faults of one direction (probabilities per datagram, times in seconds)."""

    drop: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0
    reorder: float = 0.0
    delay_s: tuple[float, float] = (0.0, 0.0)
    reorder_s: float = 0.05
    cuts: tuple[tuple[float, float], ...] = ()
    bandwidth_bytes_s: float = 0.0  # 0: unlimited
    queue_bytes: int = 2048  # bytes waiting for the air at most (with a bandwidth limit)

    def __post_init__(self) -> None:
        if self.bandwidth_bytes_s < 0.0 or self.queue_bytes < 0:
            raise ValueError(f"Faults.bandwidth_bytes_s {self.bandwidth_bytes_s!r} and "
                             f"queue_bytes {self.queue_bytes!r} must be >= 0")
        for name in ("drop", "duplicate", "corrupt", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"Faults.{name} must be a probability in [0, 1], got {p!r}")
        lo, hi = self.delay_s
        if not 0.0 <= lo <= hi <= 5.0:
            raise ValueError(f"Faults.delay_s needs 0 <= lo <= hi <= 5 s, got {self.delay_s}")


@dataclass
class RelayStats:
    """Counters of one direction."""

    received: int = 0
    forwarded: int = 0
    dropped: int = 0
    duplicated: int = 0
    corrupted: int = 0
    reordered: int = 0
    cut: int = 0
    no_peer: int = 0
    overflow: int = 0  # dropped by the bandwidth limit (queue full)
    forwarded_bytes: int = 0


@dataclass(order=True)
class _Pending:
    due: float
    seq: int
    data: bytes = field(compare=False)
    dest: Address = field(compare=False)


class FaultRelay:
    """See the module doc.

    Parameters
    ----------
    target : the vehicle's UDP address.
    to_target, from_target : faults of each direction.
    seed : RNG seed.
    bind : local address (port 0: any free port; see :attr:`address`).
    max_packets, max_lifetime_s : bounds after which the relay stops by itself.
    """

    def __init__(
        self,
        target: Address,
        *,
        to_target: Faults = Faults(),
        from_target: Faults = Faults(),
        seed: int = 0,
        bind: Address = ("127.0.0.1", 0),
        max_packets: int = 500_000,
        max_lifetime_s: float = 600.0,
    ) -> None:
        if not bind[0].startswith("127."):
            raise ValueError(f"the relay binds to loopback only, got {bind[0]!r}")
        self.target = target
        self.faults = {"up": to_target, "down": from_target}
        self.stats = {"up": RelayStats(), "down": RelayStats()}
        self._rng = {"up": random.Random(seed), "down": random.Random(seed + 1)}
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self._count_drops = _RXQ_OVFL is not None and _CMSG_SPACE > 0
        if self._count_drops and _RXQ_OVFL is not None:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _RXQ_OVFL, 1)
            except OSError:
                self._count_drops = False
        self.socket_drops = 0  # datagrams the kernel dropped before the relay read them
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.max_packets, self.max_lifetime_s = max_packets, max_lifetime_s
        self.peer: Address | None = None
        self._queue: list[_Pending] = []
        self._seq = 0
        self._air_free = {"up": 0.0, "down": 0.0}  # when each direction's "radio" is free
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()

    @property
    def started_at(self) -> float:
        """``time.monotonic()`` at :meth:`start`: the origin of the cuts' times."""
        return self._t0

    @property
    def address(self) -> Address:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def start(self) -> FaultRelay:
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="fault-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.sock.close()

    def __enter__(self) -> FaultRelay:
        return self.start()

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    # -- loop ----------------------------------------------------------------------------------

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.sock, selectors.EVENT_READ)
        total = 0
        while not self._stop.is_set():
            now = time.monotonic()
            if total >= self.max_packets or now - self._t0 > self.max_lifetime_s:
                break
            timeout = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0].due - now))
            if sel.select(timeout):
                total += self._read_all()
            self._send_due(time.monotonic())
        sel.close()

    def _read_all(self) -> int:
        count = 0
        while True:
            try:
                data, addr = self._recv()
            except (BlockingIOError, InterruptedError):
                return count
            except OSError:
                return count  # ICMP port unreachable from an earlier send
            count += 1
            if addr == self.target:
                self._route("down", data, self.peer)
            else:
                self.peer = (str(addr[0]), int(addr[1]))
                self._route("up", data, self.target)

    def _recv(self) -> tuple[bytes, Address]:
        if not self._count_drops:
            data, addr = self.sock.recvfrom(65535)
            return data, addr
        data, anc, _flags, addr = self.sock.recvmsg(65535, _CMSG_SPACE)
        for level, kind, payload in anc:
            if level == socket.SOL_SOCKET and kind == _RXQ_OVFL and len(payload) >= 4:
                self.socket_drops = int.from_bytes(payload[:4], "little")
        return data, addr

    def _route(self, way: str, data: bytes, dest: Address | None) -> None:
        st, f, rng = self.stats[way], self.faults[way], self._rng[way]
        st.received += 1
        if dest is None:
            st.no_peer += 1
            return
        elapsed = time.monotonic() - self._t0
        if any(t0 <= elapsed < t0 + d for t0, d in f.cuts):
            st.cut += 1
            return
        if rng.random() < f.drop:
            st.dropped += 1
            return
        copies = 2 if rng.random() < f.duplicate else 1
        st.duplicated += copies - 1
        for _ in range(copies):
            leaves = self._on_air(way, len(data))
            if leaves is None:
                st.overflow += 1
                continue
            self._schedule(way, self._maybe_corrupt(way, data), dest, leaves)

    def _on_air(self, way: str, size: int) -> float | None:
        """When a datagram of ``size`` bytes has been sent through the bandwidth limit (now
        without one); None when the queue in front of it is full."""
        now = time.monotonic()
        rate = self.faults[way].bandwidth_bytes_s
        if rate <= 0.0:
            return now
        start = max(now, self._air_free[way])
        if (start - now) * rate > self.faults[way].queue_bytes:
            return None
        self._air_free[way] = start + size / rate
        return self._air_free[way]

    def _maybe_corrupt(self, way: str, data: bytes) -> bytes:
        rng = self._rng[way]
        if not data or rng.random() >= self.faults[way].corrupt:
            return data
        self.stats[way].corrupted += 1
        buf = bytearray(data)
        i = rng.randrange(len(buf))
        buf[i] ^= 1 << rng.randrange(8)
        return bytes(buf)

    def _schedule(self, way: str, data: bytes, dest: Address, leaves: float) -> None:
        f, rng = self.faults[way], self._rng[way]
        delay = rng.uniform(*f.delay_s)
        if rng.random() < f.reorder:
            delay += f.reorder_s
            self.stats[way].reordered += 1
        self._seq += 1
        heapq.heappush(self._queue, _Pending(leaves + delay, self._seq, data, dest))

    def _send_due(self, now: float) -> None:
        while self._queue and self._queue[0].due <= now:
            p = heapq.heappop(self._queue)
            way = "down" if p.dest != self.target else "up"
            try:
                self.sock.sendto(p.data, p.dest)
                self.stats[way].forwarded += 1
                self.stats[way].forwarded_bytes += len(p.data)
            except OSError:
                self.stats[way].dropped += 1
