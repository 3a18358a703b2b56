"""The session journal: append-only JSONL, one line per event as it happens, flushed.

Line kinds (every line has ``seq``, ``kind`` and ``wall_utc``):

- ``header``: first line; ``data`` holds ``format``, the scenario (its raw TOML table and
  path) and the session options (keep, mode, seed, ...), enough to rebuild the configuration;
- ``event``: one event fed to :class:`groundtune.protocol.session.Session`, the commands it
  returned and the state after it (``event``, ``commands``, ``state``). Ticks that changed
  nothing are not written;
- ``note``: anything else the driver wants on record (``data``: telemetry statistics, echoes,
  operator messages).

Values are encoded losslessly: dataclasses as objects tagged ``__type__``, numpy arrays as
``{"__nd__": ..., "dtype": ...}``, non-finite floats as ``{"__float__": "nan"}``, tuples as
lists (decoded back to tuples). Because the session machine is deterministic, feeding the
journaled events to a new machine reaches the same state (:func:`rebuild_session`, used to
resume) and reproduces the same commands (:func:`replay_journal`). A process killed while
writing leaves at most one incomplete last line, which :func:`read_journal` skips.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import IO, Any

import numpy as np

from groundtune.core import measured_reclose, placement, tuner
from groundtune.errors import DataError
from groundtune.protocol import session as ses
from groundtune.session.scenario import Scenario, scenario_from_dict

__all__ = [
    "FORMAT",
    "JournalWriter",
    "JournalEntry",
    "Journal",
    "ReplayReport",
    "encode",
    "decode",
    "read_journal",
    "rebuild_session",
    "replay_journal",
    "journal_header",
    "config_from_header",
]

FORMAT = "groundtune-journal/1"

_TYPES: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        *ses.EVENT_TYPES, *ses.COMMAND_TYPES, ses.ExcitationPlan, ses.Outcome,
        tuner.MetricEstimate, tuner.Observation, tuner.ManeuverPlan, tuner.Sensitivity,
        tuner.GainProposal, tuner.Stop, placement.LinearModel, placement.FeedbackTerm,
        measured_reclose.MeasuredResponse,
    )
}


def encode(value: Any) -> Any:
    """Encode a value (dataclasses, arrays, tuples, enums, floats) as JSON-ready data."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {"__type__": type(value).__name__}
        for f in dataclasses.fields(value):
            out[f.name] = encode(getattr(value, f.name))
        return out
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"__nd__": encode(value.real.tolist()), "imag": encode(value.imag.tolist()),
                    "dtype": str(value.dtype)}
        return {"__nd__": encode(value.tolist()), "dtype": str(value.dtype)}
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return x if math.isfinite(x) else {"__float__": repr(x)}
    if isinstance(value, (tuple, list)):
        return [encode(v) for v in value]
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    raise DataError(f"cannot journal a value of type {type(value).__name__}: {value!r}")


def decode(data: Any) -> Any:
    """Inverse of :func:`encode` (lists come back as tuples)."""
    if isinstance(data, list):
        return tuple(decode(v) for v in data)
    if not isinstance(data, dict):
        return data
    if "__float__" in data:
        return float(data["__float__"])
    if "__nd__" in data:
        real = np.array(_plain(decode(data["__nd__"])), dtype=np.float64)
        if "imag" in data:
            return real + 1j * np.array(_plain(decode(data["imag"])), dtype=np.float64)
        return real.astype(data.get("dtype", "float64"))
    if "__type__" in data:
        name = data["__type__"]
        cls = _TYPES.get(name)
        if cls is None:
            raise DataError(f"unknown journal record type {name!r}")
        return cls(**{k: decode(v) for k, v in data.items() if k != "__type__"})
    return {k: decode(v) for k, v in data.items()}


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def _now_utc() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


class JournalWriter:
    """Append-only JSONL writer; every line is flushed (and optionally fsynced) at once.

    Parameters
    ----------
    path : journal file.
    header : header data for a new journal (scenario, options); None when appending.
    append : continue an existing journal (resume) instead of creating a new one.
    fsync : also ``os.fsync`` after every line (survives power loss, slower).
    """

    def __init__(self, path: str | Path, header: dict[str, Any] | None = None, *,
                 append: bool = False, fsync: bool = False) -> None:
        self.path = Path(path)
        self._fsync = fsync
        self._last: ses.State | None = None
        if append:
            self._seq = _last_seq(self.path) + 1
            self._fh: IO[str] = self.path.open("a", encoding="utf-8")
        else:
            if header is None:
                raise DataError("a new journal needs a header (scenario and options)")
            self._seq = 0
            try:
                self._fh = self.path.open("x", encoding="utf-8")
            except FileExistsError:
                raise DataError(f"journal {str(self.path)!r} already exists: start a new session "
                                f"in another --out directory, or continue it with --resume "
                                f"{self.path}") from None
            self._line({"kind": "header", "data": {"format": FORMAT, **header}})

    def record(self, event: ses.Event, commands: Sequence[ses.Command], state: ses.State) -> None:
        """Write one handled event with the commands it produced and the state after it."""
        if isinstance(event, ses.Tick) and not commands and self._last == state:
            return
        self._last = state
        self._line({"kind": "event", "event": encode(event),
                    "commands": [encode(c) for c in commands], "state": state.value})

    def note(self, what: str, **data: Any) -> None:
        """Write a free-form note (``data`` must be encodable)."""
        self._line({"kind": "note", "what": what, "data": encode(data)})

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def __enter__(self) -> JournalWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _line(self, obj: dict[str, Any]) -> None:
        line = json.dumps({"seq": self._seq, "wall_utc": _now_utc(), **obj}, allow_nan=False)
        self._fh.write(line + "\n")
        self._fh.flush()
        if self._fsync:
            os.fsync(self._fh.fileno())
        self._seq += 1


@dataclass(frozen=True)
class JournalEntry:
    """One ``event`` line, decoded."""

    seq: int
    event: ses.Event
    commands: tuple[ses.Command, ...]
    state: str


@dataclass(frozen=True)
class Journal:
    """A journal read back.

    Attributes
    ----------
    header : the header data.
    entries : the event lines in order.
    notes : the note lines (raw dicts).
    truncated : the last line was incomplete and was skipped.
    """

    header: dict[str, Any]
    entries: tuple[JournalEntry, ...]
    notes: tuple[dict[str, Any], ...]
    truncated: bool

    @property
    def events(self) -> tuple[ses.Event, ...]:
        """The events, in order."""
        return tuple(e.event for e in self.entries)


def read_journal(path: str | Path) -> Journal:
    """Read a journal; an incomplete last line (killed process) is skipped.

    Raises
    ------
    DataError
        If the file has no header, a line other than the last is corrupt, or the format is not
        :data:`FORMAT`.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    records, truncated = _parse_lines(lines, str(path))
    if not records or records[0].get("kind") != "header":
        raise DataError(f"{path}: no journal header on the first line")
    header = records[0]["data"]
    if header.get("format") != FORMAT:
        raise DataError(f"{path}: journal format {header.get('format')!r}, expected {FORMAT!r}")
    entries = tuple(
        JournalEntry(r["seq"], decode(r["event"]), tuple(decode(c) for c in r["commands"]),
                     r["state"])
        for r in records[1:] if r["kind"] == "event")
    notes = tuple(r for r in records[1:] if r["kind"] == "note")
    return Journal(header, entries, notes, truncated)


def _parse_lines(lines: list[str], where: str) -> tuple[list[dict[str, Any]], bool]:
    records: list[dict[str, Any]] = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as err:
            if i == len(lines) - 1:
                return records, True
            raise DataError(f"{where}: line {i + 1} is not valid JSON: {err}") from err
    return records, False


def _last_seq(path: Path) -> int:
    records, _ = _parse_lines(path.read_text(encoding="utf-8").splitlines(), str(path))
    if not records:
        raise DataError(f"{path}: cannot append to an empty journal")
    return int(records[-1]["seq"])


def rebuild_session(events: Iterable[ses.Event], config: ses.SessionConfig) -> ses.Session:
    """A new session machine fed with ``events`` (commands discarded): the resume point.

    Continue with ``session.handle(Resume(now, vehicle_gains))``: the maneuver that was in
    progress is flown again, the completed ones are not.
    """
    machine = ses.Session(config)
    for ev in events:
        machine.handle(ev)
    return machine


@dataclass(frozen=True)
class ReplayReport:
    """Result of re-deciding a journal.

    Attributes
    ----------
    session : the machine after all events.
    matched : number of events whose commands were reproduced exactly.
    mismatches : (seq, journaled commands, replayed commands) for the others.
    """

    session: ses.Session
    matched: int
    mismatches: tuple[tuple[int, tuple[Any, ...], tuple[Any, ...]], ...]

    @property
    def identical(self) -> bool:
        """Every event produced the journaled commands."""
        return not self.mismatches


def replay_journal(journal: Journal, config: ses.SessionConfig) -> ReplayReport:
    """Feed a journal's events to a new machine and compare its commands with the journal."""
    machine = ses.Session(config)
    matched, mismatches = 0, []
    for entry in journal.entries:
        got = tuple(machine.handle(entry.event))
        if encode(got) == encode(entry.commands):
            matched += 1
        else:
            mismatches.append((entry.seq, entry.commands, got))
    return ReplayReport(machine, matched, tuple(mismatches))


def journal_header(scenario: Scenario, *, keep: bool = False, mode: str = "live",
                   start_gains: tuple[float, ...] | None = None,
                   **extra: Any) -> dict[str, Any]:
    """Header data for a new journal: the scenario (raw table) and the session options.

    ``extra`` (e.g. ``seed``, ``connect``) is stored as well, for the record.
    """
    return {"scenario": {"source": scenario.source, "raw": encode(dict(scenario.raw))},
            "options": {"keep": keep, "mode": mode,
                        "start_gains": None if start_gains is None else list(start_gains),
                        **encode(extra)}}


def config_from_header(header: Mapping[str, Any], *, keep: bool | None = None
                       ) -> ses.SessionConfig:
    """Rebuild the session configuration a journal was written with (``keep`` may override).

    Raises
    ------
    DataError
        If the header lacks the scenario.
    """
    try:
        raw, source = header["scenario"]["raw"], header["scenario"]["source"]
        opts = header["options"]
    except (KeyError, TypeError) as err:
        raise DataError(f"journal header has no scenario/options: {err}") from err
    scenario = scenario_from_dict(_plain_tree(raw), source=f"journal ({source})")
    start = opts.get("start_gains")
    return scenario.session_config(
        keep=opts.get("keep", False) if keep is None else keep, mode=opts.get("mode", "live"),
        start_gains=None if start is None else tuple(float(x) for x in start))


def _plain_tree(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain_tree(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain_tree(v) for v in value]
    return value
