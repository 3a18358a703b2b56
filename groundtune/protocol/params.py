"""Sans-I/O MAVLink parameter client: events in, commands out, time passed in.

Theory of operation
-------------------
The MAVLink parameter protocol has one acknowledgement: PARAM_VALUE. A write (PARAM_SET) is
confirmed only by a PARAM_VALUE for the same name whose value matches what was written within a
relative tolerance; a vehicle that refuses a write echoes the old value. Silence is a failure,
never a success. PARAM_ERROR (newer firmware) is acted on when it arrives but never waited for.

:class:`ParamClient` holds the state of every operation in flight. The driver (``link.params_io``
live, or a test) does three things, in any order, with its own clock:

- ``client.receive(event, now_s)`` for every :class:`ParamValue` / :class:`ParamError` seen,
- ``client.tick(now_s)`` at least at ``client.next_deadline()``,
- sends every command from ``client.take_commands()`` and collects ``client.take_results()``.

Rules (all of them live here):

1. One write at a time (the others queue), PARAM_SET transmissions at most every
   ``min_set_interval_s`` (ArduPilot drops echoes when its save queue is full).
2. A write is sent, then re-sent after ``timeout_s`` without a matching echo, or at once (subject
   to rule 1) after a mismatching echo, up to ``tries`` transmissions in all.
3. A matching echo at any time confirms the write; echoes for names without an operation only
   update the cache. A late duplicate of an echo after confirmation is therefore harmless.
4. The last try always gets its full timeout (a matching echo may still be on its way). Then:
   no echo at all -> :class:`~groundtune.errors.ParamTimeout`; an echo with another value ->
   :class:`~groundtune.errors.ParamRejected` naming the value echoed.
5. PARAM_ERROR for a name being written or read ends that operation with ParamRejected.
   A write to a name is not sent before ``timeout_s`` after the last PARAM_SET of the previous
   write to that name: a retry still on its way (one-way latency < timeout) must not land after
   the newer value and overwrite it unseen.
6. Read-all: PARAM_REQUEST_LIST, collect by index, and when the stream pauses for ``list_gap_s``
   re-request the missing indices one by one (at most ``tries`` rounds).

Encodings (``Encoding``): ``"c_cast"`` (ArduPilot: the float field holds the value converted to
float) and ``"bytewise"`` (PX4: integer parameters carry their bits in the float field, and
``param_type`` must match the parameter's type).

The events, commands, results and encodings are in :mod:`groundtune.protocol.param_messages`
and re-exported here; this module is the client's state machine.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from groundtune.errors import ParamRejected, ParamTimeout
from groundtune.protocol.param_messages import (
    ENCODINGS,
    INDEX_NONE,
    PARAM_ERROR_REASONS,
    Command,
    Encoding,
    MavParamType,
    OpFailed,
    ParamEntry,
    ParamError,
    ParamValue,
    ParamValueError,
    ReadAllDone,
    ReadDone,
    Result,
    SendParamList,
    SendParamRead,
    SendParamSet,
    WriteConfirmed,
    decode_value,
    encode_value,
    values_match,
)

__all__ = [
    "Encoding",
    "ENCODINGS",
    "MavParamType",
    "ParamValueError",
    "ParamValue",
    "ParamError",
    "SendParamSet",
    "SendParamRead",
    "SendParamList",
    "Command",
    "ReadDone",
    "ReadAllDone",
    "WriteConfirmed",
    "OpFailed",
    "Result",
    "ParamEntry",
    "ParamClient",
    "encode_value",
    "decode_value",
    "values_match",
    "PARAM_ERROR_REASONS",
    "INDEX_NONE",
]

_HASH_CHECK = "_HASH_CHECK"  # PX4's pseudo-parameter at the start of a list


# ---------------------------------------------------------------------------------------------
# Operation state


@dataclass
class _Write:
    name: str
    value: float
    param_type: int
    tries: int = 0
    deadline: float = math.inf
    last_echo: float | None = None
    resend_now: bool = True


@dataclass
class _Read:
    name: str
    tries: int = 0
    deadline: float = -math.inf


@dataclass
class _ReadAll:
    seen: dict[int, ParamEntry] = field(default_factory=dict)
    count: int | None = None
    rounds: int = 0
    deadline: float = -math.inf
    requested: bool = False


class ParamClient:
    """State of the parameter operations of one vehicle component.

    Parameters
    ----------
    encoding : "c_cast" (ArduPilot, SITL) or "bytewise" (PX4).
    timeout_s : time to wait for an echo before re-sending [s].
    tries : transmissions of a request before giving up (>= 1).
    rtol : relative tolerance of echo matching.
    min_set_interval_s : least time between two PARAM_SET transmissions [s].
    list_gap_s : pause in a PARAM_VALUE list stream taken as its end [s].
    """

    def __init__(
        self,
        encoding: Encoding = "c_cast",
        *,
        timeout_s: float = 1.0,
        tries: int = 4,
        rtol: float = 1e-4,
        min_set_interval_s: float = 0.1,
        list_gap_s: float = 0.5,
    ) -> None:
        if encoding not in ENCODINGS:
            raise ParamValueError(f"unknown encoding {encoding!r}; valid: {', '.join(ENCODINGS)}")
        if tries < 1 or timeout_s <= 0.0 or rtol < 0.0 or min_set_interval_s < 0.0:
            raise ParamValueError(
                f"bad client settings: tries={tries}, timeout_s={timeout_s}, rtol={rtol}, "
                f"min_set_interval_s={min_set_interval_s}"
            )
        self.encoding: Encoding = encoding
        self.timeout_s, self.tries, self.rtol = timeout_s, tries, rtol
        self.min_set_interval_s, self.list_gap_s = min_set_interval_s, list_gap_s
        self.cache: dict[str, ParamEntry] = {}
        self._writes: deque[_Write] = deque()
        self._reads: dict[str, _Read] = {}
        self._read_all: _ReadAll | None = None
        self._last_set_s = -math.inf
        self._last_set_by_name: dict[str, float] = {}
        self._commands: list[Command] = []
        self._results: list[Result] = []

    # -- requests ------------------------------------------------------------------------------

    def write(self, name: str, value: float, now_s: float, param_type: int | None = None) -> None:
        """Queue a write of ``value``; the type defaults to the cached one, else REAL32.

        Raises :class:`ParamValueError` at once when the value cannot be encoded.
        """
        ptype = param_type if param_type is not None else self._cached_type(name)
        encode_value(name, value, ptype, self.encoding)  # validate now, locally
        self._writes.append(_Write(name, float(value), ptype))
        self.tick(now_s)

    def read(self, name: str, now_s: float) -> None:
        """Request one parameter by name (a second request for the same name joins the first)."""
        self._reads.setdefault(name, _Read(name))
        self.tick(now_s)

    def read_all(self, now_s: float) -> None:
        """Request the whole parameter list."""
        if self._read_all is None:
            self._read_all = _ReadAll()
        self.tick(now_s)

    @property
    def busy(self) -> bool:
        """Whether any operation is in flight or queued."""
        return bool(self._writes or self._reads or self._read_all is not None)

    def take_commands(self) -> list[Command]:
        out, self._commands = self._commands, []
        return out

    def take_results(self) -> list[Result]:
        out, self._results = self._results, []
        return out

    def next_deadline(self) -> float | None:
        """Earliest time at which :meth:`tick` has something to do, or None when idle."""
        times = [r.deadline for r in self._reads.values()]
        if self._read_all is not None:
            times.append(self._read_all.deadline)
        if self._writes:
            w = self._writes[0]
            resend = w.resend_now and w.tries < self.tries
            times.append(self._earliest_send(w) if resend else w.deadline)
        return min(times) if times else None

    def _cached_type(self, name: str) -> int:
        entry = self.cache.get(name)
        return entry.param_type if entry is not None else MavParamType.REAL32

    # -- events --------------------------------------------------------------------------------

    def receive(self, event: ParamValue | ParamError, now_s: float) -> None:
        """Feed one PARAM_VALUE or PARAM_ERROR from the vehicle."""
        if isinstance(event, ParamError):
            self._on_error(event)
        else:
            self._on_value(event)
        self.tick(now_s)

    def _on_value(self, ev: ParamValue) -> None:
        if ev.name == _HASH_CHECK:
            return
        value = decode_value(ev.wire_value, ev.param_type, self.encoding)
        index = ev.index if ev.index != INDEX_NONE else -1
        entry = ParamEntry(ev.name, value, ev.param_type, index)
        old = self.cache.get(ev.name)
        if index < 0 and old is not None:
            entry = ParamEntry(ev.name, value, ev.param_type, old.index)
        self.cache[ev.name] = entry
        if ev.name in self._reads:
            del self._reads[ev.name]
            self._results.append(ReadDone(entry))
        if self._read_all is not None:
            self._on_list_value(self._read_all, ev, entry)
        if self._writes and self._writes[0].name == ev.name:
            self._on_echo(self._writes[0], value)

    def _on_list_value(self, op: _ReadAll, ev: ParamValue, entry: ParamEntry) -> None:
        if ev.index == INDEX_NONE or ev.index < 0:
            return
        op.count = ev.count
        op.seen[ev.index] = entry
        if op.requested:
            op.deadline = -math.inf  # restart the gap timer at the next tick

    def _on_echo(self, w: _Write, value: float) -> None:
        if w.tries == 0:
            return  # an echo from before our first PARAM_SET: not about this write
        if values_match(value, w.value, self.rtol):
            self._writes.popleft()
            self._results.append(WriteConfirmed(w.name, w.value, value, w.tries))
        else:
            w.last_echo = value
            w.resend_now = True

    def _on_error(self, ev: ParamError) -> None:
        reason = PARAM_ERROR_REASONS.get(ev.error, f"PARAM_ERROR code {ev.error}")
        if self._writes and self._writes[0].name == ev.name and self._writes[0].tries > 0:
            w = self._writes.popleft()
            err = ParamRejected(w.name, w.value, f"PARAM_ERROR: {reason}")
            self._results.append(OpFailed("write", w.name, err))
        if ev.name in self._reads:
            del self._reads[ev.name]
            err = ParamRejected(ev.name, math.nan, f"PARAM_ERROR on read: {reason}")
            self._results.append(OpFailed("read", ev.name, err))

    # -- time ----------------------------------------------------------------------------------

    def tick(self, now_s: float) -> None:
        """Advance timers: send due requests, re-send overdue ones, fail exhausted ones."""
        self._tick_writes(now_s)
        for r in list(self._reads.values()):
            self._tick_read(r, now_s)
        if self._read_all is not None:
            self._tick_read_all(self._read_all, now_s)

    def _tick_writes(self, now_s: float) -> None:
        while self._writes:
            w = self._writes[0]
            if w.tries >= self.tries:  # no more tries: the last one gets its full timeout
                if now_s < w.deadline:
                    return
                self._writes.popleft()
                self._results.append(OpFailed("write", w.name, self._write_error(w)))
                continue
            if not (w.resend_now or now_s >= w.deadline):
                return
            if now_s < self._earliest_send(w):
                return
            wire = encode_value(w.name, w.value, w.param_type, self.encoding)
            self._commands.append(SendParamSet(w.name, wire, w.param_type))
            w.tries += 1
            w.resend_now = False
            w.deadline = now_s + self.timeout_s
            self._last_set_s = now_s
            self._last_set_by_name[w.name] = now_s
            return

    def _earliest_send(self, w: _Write) -> float:
        t = self._last_set_s + self.min_set_interval_s
        if w.tries == 0:  # a new write: let the previous write's retries to this name land
            t = max(t, self._last_set_by_name.get(w.name, -math.inf) + self.timeout_s)
        return t

    def _write_error(self, w: _Write) -> ParamTimeout | ParamRejected:
        if w.last_echo is None:
            return ParamTimeout(w.name, w.value, w.tries)
        return ParamRejected(
            w.name, w.value, f"echoed {w.last_echo!r} instead after {w.tries} tries"
        )

    def _tick_read(self, r: _Read, now_s: float) -> None:
        if now_s < r.deadline:
            return
        if r.tries >= self.tries:
            del self._reads[r.name]
            self._results.append(OpFailed("read", r.name, ParamTimeout(r.name, None, r.tries)))
            return
        self._commands.append(SendParamRead(r.name, -1))
        r.tries += 1
        r.deadline = now_s + self.timeout_s

    def _tick_read_all(self, op: _ReadAll, now_s: float) -> None:
        if op.count is not None and len(op.seen) >= op.count:
            self._finish_read_all(op)
            return
        if not op.requested:
            self._commands.append(SendParamList())
            op.requested, op.rounds = True, 1
            op.deadline = now_s + self.timeout_s
            return
        if op.deadline == -math.inf:  # a value arrived: wait for the stream to pause
            op.deadline = now_s + self.list_gap_s
            return
        if now_s < op.deadline:
            return
        self._next_list_round(op, now_s)

    def _next_list_round(self, op: _ReadAll, now_s: float) -> None:
        if op.rounds >= self.tries:
            self._read_all = None
            got = f"{len(op.seen)} of {op.count}" if op.count is not None else "nothing"
            err = ParamTimeout(f"* (read-all: got {got})", None, op.rounds)
            self._results.append(OpFailed("read_all", "*", err))
            return
        op.rounds += 1
        op.deadline = now_s + self.timeout_s
        if op.count is None:
            self._commands.append(SendParamList())
            return
        for i in range(op.count):
            if i not in op.seen:
                self._commands.append(SendParamRead("", i))

    def _finish_read_all(self, op: _ReadAll) -> None:
        self._read_all = None
        params = {e.name: self.cache.get(e.name, e) for e in op.seen.values()}
        self._results.append(ReadAllDone(params, op.count or 0))
