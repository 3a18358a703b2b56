"""Record and read standard .tlog files: per packet an 8-byte big-endian µs timestamp + raw frame.

Writing (:class:`TlogWriter`): every live :class:`~groundtune.link.connection.Connection` records
all packets it receives and sends as they go. The file is flushed at least every
``flush_interval_s`` (default 0.5 s), so that a crash loses at most that much. MAVLink 2 signatures
are stripped (the frame is re-framed unsigned with a fresh CRC) and SETUP_SIGNING is never written,
so that a log never carries key material.

Reading (:func:`read_tlog`, :class:`TlogReader`): yields the same pymavlink message objects the
live link delivers, in file order, as fast as possible or paced at a given speed. It never raises
on damage. Bytes that do not frame as a valid packet (bad CRC, bad length, unknown id with no valid
frame after it) are skipped up to the next valid frame; a packet cut by the end of the file is
dropped; a timestamp that jumps (backwards, or forwards by more than ``max_jump_s``) and is not
confirmed by the next frame is skipped. Everything skipped is counted in :class:`TlogStats`.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from groundtune.link._mav import mavlink, new_codec

__all__ = ["TlogWriter", "TlogEntry", "TlogStats", "TlogReader", "read_tlog", "strip_signature"]

_TS = struct.Struct(">Q")
_V1, _V2 = 0xFE, 0xFD
_SIGNED = 0x01
_SIG_LEN = 13
_SETUP_SIGNING_ID = 256


def strip_signature(frame: bytes) -> bytes:
    """The same MAVLink 2 frame unsigned (flag cleared, signature dropped, CRC recomputed)."""
    if len(frame) < 12 or frame[0] != _V2 or not frame[2] & _SIGNED:
        return frame
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    body = bytearray(frame[: len(frame) - _SIG_LEN - 2])
    body[2] &= ~_SIGNED & 0xFF
    msgtype = mavlink.mavlink_map.get(msgid)
    if msgtype is None:
        return frame  # cannot recompute the CRC of an unknown message: keep as received
    crc = mavlink.x25crc(bytes(body[1:]) + bytes([msgtype.crc_extra]))
    return bytes(body) + struct.pack("<H", crc.crc)


class TlogWriter:
    """Append packets to a .tlog file, flushed at least every ``flush_interval_s`` [s].

    Parameters
    ----------
    path : file to create (truncated when it exists).
    flush_interval_s : longest time a written packet may stay in the buffer [s].
    clock : wall clock in seconds since the epoch (the tlog's time base).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = 0.5,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.path = Path(path)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self._flush_interval_s = flush_interval_s
        self._clock = clock
        self._last_flush = clock()
        self.packets = 0

    def write_frame(self, frame: bytes, t_unix_s: float | None = None) -> None:
        """Record one raw MAVLink frame (stripped of its signature)."""
        if len(frame) >= 10 and frame[0] == _V2:
            if frame[7] | (frame[8] << 8) | (frame[9] << 16) == _SETUP_SIGNING_ID:
                return
        now = self._clock()
        stamp = now if t_unix_s is None else t_unix_s
        self._file.write(_TS.pack(int(stamp * 1e6) & ~3) + strip_signature(frame))
        self.packets += 1
        if now - self._last_flush >= self._flush_interval_s:
            self.flush()

    def write_message(self, msg: Any, t_unix_s: float | None = None) -> None:
        """Record a pymavlink message as it was on the wire."""
        buf = msg.get_msgbuf()
        if buf:
            self.write_frame(bytes(buf), t_unix_s)

    def tick(self) -> None:
        """Flush if the interval has passed (call when idle so nothing waits in the buffer)."""
        if self._clock() - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = self._clock()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


@dataclass(frozen=True)
class TlogEntry:
    """One packet of a tlog: ``t_unix_s`` is the ground time it was logged, ``msg`` the message."""

    t_unix_s: float
    msg: Any


@dataclass
class TlogStats:
    """What a read kept and skipped (updated as the reader goes)."""

    messages: int = 0
    corrupt_regions: int = 0
    skipped_bytes: int = 0
    unknown_messages: int = 0
    truncated_tail_bytes: int = 0
    time_jumps: int = 0
    time_jump_skipped: int = 0
    by_type: dict[str, int] = field(default_factory=dict)

    @property
    def damaged(self) -> bool:
        return bool(self.corrupt_regions or self.truncated_tail_bytes or self.time_jump_skipped)

    def summary(self) -> str:
        return (
            f"{self.messages} messages; {self.corrupt_regions} corrupt regions "
            f"({self.skipped_bytes} bytes skipped); truncated tail {self.truncated_tail_bytes} "
            f"bytes; {self.time_jumps} time jumps ({self.time_jump_skipped} packets skipped); "
            f"{self.unknown_messages} unknown messages"
        )


def _frame_len(data: bytes, at: int) -> int | None:
    """Length of the frame starting at ``at`` from its header, None if not a frame start."""
    n = len(data)
    if at >= n:
        return None
    magic = data[at]
    if magic == _V2:
        if at + 3 > n:
            return -1
        return 12 + data[at + 1] + (_SIG_LEN if data[at + 2] & _SIGNED else 0)
    if magic == _V1:
        if at + 2 > n:
            return -1
        return 8 + data[at + 1]
    return None


_OK, _BAD, _CUT, _UNKNOWN = range(4)


class TlogReader:
    """Iterate over the packets of a tlog, skipping and counting damage (see module doc).

    Parameters
    ----------
    source : path of the file, or its bytes.
    max_jump_s : largest forward step of the tlog clock taken as normal [s].
    backwards_tol_s : largest backward step taken as normal [s].
    """

    def __init__(
        self, source: str | Path | bytes, *, max_jump_s: float = 300.0, backwards_tol_s: float = 1.0
    ) -> None:
        self._data = source if isinstance(source, bytes) else Path(source).read_bytes()
        self.name = "<bytes>" if isinstance(source, bytes) else str(source)
        self._max_jump_s, self._back_s = max_jump_s, backwards_tol_s
        self._codec = new_codec()
        self.stats = TlogStats()

    def __iter__(self) -> Iterator[TlogEntry]:
        self.stats = TlogStats()
        for entry in self._time_filter(self._frames()):
            self.stats.messages += 1
            kind = entry.msg.get_type()
            self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
            yield entry

    def replay(
        self,
        speed: float | None = None,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> Iterator[TlogEntry]:
        """The stream paced at ``speed`` times the recorded rate (None: as fast as possible).

        Each entry is yielded once ``clock()`` (wall seconds) has advanced by its recorded
        offset / ``speed`` since the first; ``sleep`` waits (both injectable for tests)."""
        t0: float | None = None
        wall0 = clock()
        for entry in self:
            if speed is not None:
                t0 = entry.t_unix_s if t0 is None else t0
                wait = (entry.t_unix_s - t0) / speed - (clock() - wall0)
                if wait > 0:
                    sleep(wait)
            yield entry

    # -- framing -------------------------------------------------------------------------------

    def _try(self, pos: int) -> tuple[int, Any, int]:
        data = self._data
        flen = _frame_len(data, pos + 8)
        if flen is None:
            return _BAD, None, pos
        if flen < 0 or pos + 8 + flen > len(data):
            return _CUT, None, pos
        end = pos + 8 + flen
        try:
            msg = self._codec.decode(bytearray(data[pos + 8 : end]))
        except (mavlink.MAVError, struct.error, IndexError, ValueError, TypeError):
            return _BAD, None, pos
        msg._timestamp = _TS.unpack_from(data, pos)[0] * 1e-6
        if isinstance(msg, mavlink.MAVLink_unknown):
            return _UNKNOWN, msg, end
        return _OK, msg, end

    def _resync(self, start: int) -> int | None:
        data = self._data
        j = start + 8
        while True:
            cands = [k for k in (data.find(b"\xfd", j), data.find(b"\xfe", j)) if k >= 0]
            if not cands:
                return None
            k = min(cands)
            if self._try(k - 8)[0] == _OK:
                return k - 8
            j = k + 1

    def _frames(self) -> Iterator[TlogEntry]:
        pos, n = 0, len(self._data)
        while pos + 8 < n:
            status, msg, end = self._try(pos)
            if status == _UNKNOWN:
                after = self._try(end)[0] if end + 8 < n else _OK
                if after in (_OK, _UNKNOWN, _CUT):
                    self.stats.unknown_messages += 1
                    pos = end
                    continue
                status = _BAD
            if status == _OK:
                yield TlogEntry(msg._timestamp, msg)
                pos = end
                continue
            nxt = self._resync(pos + 1)
            if nxt is None:
                if status == _CUT:
                    self.stats.truncated_tail_bytes += n - pos
                else:
                    self.stats.corrupt_regions += 1
                    self.stats.skipped_bytes += n - pos
                return
            self.stats.corrupt_regions += 1
            self.stats.skipped_bytes += nxt - pos
            pos = nxt
        if 0 < n - pos <= 8:
            self.stats.truncated_tail_bytes += n - pos

    def _plausible(self, t_prev: float, t_next: float) -> bool:
        return -self._back_s <= t_next - t_prev <= self._max_jump_s

    def _time_filter(self, frames: Iterator[TlogEntry]) -> Iterator[TlogEntry]:
        prev: float | None = None
        cur = next(frames, None)
        while cur is not None:
            nxt = next(frames, None)
            if prev is not None and not self._plausible(prev, cur.t_unix_s):
                self.stats.time_jumps += 1
                if nxt is None or not self._plausible(cur.t_unix_s, nxt.t_unix_s):
                    self.stats.time_jump_skipped += 1
                    cur = nxt
                    continue
            yield cur
            prev, cur = cur.t_unix_s, nxt


def read_tlog(path: str | Path, **kwargs: float) -> TlogReader:
    """A :class:`TlogReader` over ``path`` (iterate it; its ``stats`` fill as it goes)."""
    return TlogReader(path, **kwargs)
