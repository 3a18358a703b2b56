"""Blocking, verified parameter access over a live :class:`~groundtune.link.connection.Connection`.

Drives the sans-I/O :class:`~groundtune.protocol.params.ParamClient` with the real clock:
PARAM_VALUE / PARAM_ERROR from the vehicle are fed as they arrive (also while other code pumps
the connection), commands are sent as the client issues them. Each call returns only when its
operation ended: ``write`` returns the value the vehicle echoed, or raises
:class:`~groundtune.errors.ParamTimeout` / :class:`~groundtune.errors.ParamRejected`.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from groundtune.errors import LinkError, ParamRejected, ReplayWriteRefused
from groundtune.link.connection import Connection
from groundtune.protocol.params import (
    Encoding,
    MavParamType,
    OpFailed,
    ParamClient,
    ParamEntry,
    ParamError,
    ParamValue,
    ReadAllDone,
    ReadDone,
    Result,
    SendParamList,
    SendParamRead,
    SendParamSet,
    WriteConfirmed,
)

__all__ = ["ParamIO"]

_DRAIN_S = 2.0  # wall seconds of waiting messages read at most before a timeout is judged


class ParamIO:
    """Parameters of the connection's target vehicle.

    Parameters
    ----------
    conn : an open connection whose vehicle was discovered (``conn.wait_vehicle()``).
    encoding : "c_cast" (ArduPilot, SITL) or "bytewise" (PX4); see the vehicle profile.
    timeout_s, tries, rtol, min_set_interval_s : see :class:`ParamClient`.
    read_only : refuse every write (:class:`ReplayWriteRefused`).
    link_guard : an operation waiting for its answer raises
        :class:`~groundtune.errors.LinkLost` once the vehicle has been silent for the
        connection's link timeout (instead of trying on through a lost link).
    """

    def __init__(
        self,
        conn: Connection,
        encoding: Encoding = "c_cast",
        *,
        timeout_s: float = 1.0,
        tries: int = 4,
        rtol: float = 1e-4,
        min_set_interval_s: float = 0.1,
        read_only: bool = False,
        link_guard: bool = False,
    ) -> None:
        self.conn = conn
        self.link_guard = link_guard  # raise LinkLost when the vehicle falls silent mid-wait
        self.client = ParamClient(encoding, timeout_s=timeout_s, tries=tries, rtol=rtol,
                                  min_set_interval_s=min_set_interval_s)
        self.read_only = read_only
        self._done: list[Result] = []
        conn.add_listener(self._on_message)

    def close(self) -> None:
        self.conn.remove_listener(self._on_message)

    @property
    def cache(self) -> dict[str, ParamEntry]:
        """Last value seen of every parameter (PARAM_VALUE traffic, any source)."""
        return self.client.cache

    def _on_message(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.conn.target_system:
            return
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            ev: ParamValue | ParamError = ParamValue(msg.param_id, msg.param_value,
                                                     msg.param_type, msg.param_count,
                                                     msg.param_index)
        elif kind == "PARAM_ERROR":
            ev = ParamError(msg.param_id, msg.param_index, msg.error)
        else:
            return
        self.client.receive(ev, time.monotonic())
        self._flush()

    def _flush(self) -> None:
        ts, tc = self.conn.target_system, self.conn.target_component
        for cmd in self.client.take_commands():
            if isinstance(cmd, SendParamSet):
                self.conn.mav.param_set_send(ts, tc, cmd.name.encode(), cmd.wire_value,
                                             cmd.param_type)
            elif isinstance(cmd, SendParamRead):
                self.conn.mav.param_request_read_send(ts, tc, cmd.name.encode(), cmd.index)
            elif isinstance(cmd, SendParamList):
                self.conn.mav.param_request_list_send(ts, tc)
        self._done += self.client.take_results()

    def _wait(self, match: Any) -> Result:
        """Pump until a result satisfying ``match`` comes; other results stay queued."""
        while True:
            self._flush()
            for i, res in enumerate(self._done):
                if match(res):
                    return self._done.pop(i)
            if not self.client.busy:
                raise LinkError("parameter client went idle without the awaited result")
            deadline = self.client.next_deadline()
            now = time.monotonic()
            wait = 0.05 if deadline is None else min(0.05, max(0.0, deadline - now))
            self.conn.recv(wait)
            if self.link_guard:
                self.conn.check_link()
            if deadline is not None and time.monotonic() >= deadline:
                self._read_waiting()
            self.client.tick(time.monotonic())

    def _read_waiting(self) -> None:
        """Read what is already waiting (at most ``_DRAIN_S`` wall seconds) before a timer is
        judged: a ground station that fell behind (a loaded machine) has the vehicle's answer
        queued behind telemetry, and its silence is only silence once that is read."""
        end = time.monotonic() + _DRAIN_S
        while time.monotonic() < end and self.conn.recv(0.0) is not None:
            pass

    @staticmethod
    def _raise_if_failed(res: Result) -> None:
        if isinstance(res, OpFailed):
            raise res.error

    def read_all(self) -> dict[str, ParamEntry]:
        """Every parameter of the vehicle (missing indices re-requested)."""
        self.client.read_all(time.monotonic())
        res = self._wait(lambda r: isinstance(r, ReadAllDone)
                         or (isinstance(r, OpFailed) and r.kind == "read_all"))
        self._raise_if_failed(res)
        assert isinstance(res, ReadAllDone)
        return res.params

    def read(self, name: str) -> float:
        """One parameter's current value."""
        return self.read_entry(name).value

    def read_entry(self, name: str) -> ParamEntry:
        self.client.read(name, time.monotonic())
        res = self._wait(lambda r: (isinstance(r, ReadDone) and r.entry.name == name)
                         or (isinstance(r, OpFailed) and r.kind == "read" and r.name == name))
        self._raise_if_failed(res)
        assert isinstance(res, ReadDone)
        return res.entry

    def write(self, name: str, value: float, param_type: int | None = None) -> float:
        """Write and verify; returns the value the vehicle echoed.

        With the bytewise encoding the parameter's type must be known: it is read first if it
        is not in the cache.
        """
        if self.read_only:
            raise ReplayWriteRefused(f"parameter {name} = {value!r}: this link is read-only")
        if param_type is None and name in self.cache:
            param_type = self.cache[name].param_type
        if param_type is None and self.client.encoding == "bytewise":
            param_type = self.read_entry(name).param_type
        self.client.write(name, value, time.monotonic(),
                          param_type if param_type is not None else MavParamType.REAL32)
        res = self._wait(lambda r: (isinstance(r, WriteConfirmed) and r.name == name)
                         or (isinstance(r, OpFailed) and r.kind == "write" and r.name == name))
        self._raise_if_failed(res)
        assert isinstance(res, WriteConfirmed)
        return res.value

    def write_many(self, values: dict[str, float]) -> dict[str, float]:
        """Write several (in order, rate-limited); stops at the first failure (raised)."""
        return {name: self.write(name, v) for name, v in values.items()}

    def read_calibration(self, names: Iterable[str]) -> dict[str, float]:
        """Current values of ``names`` (e.g. ``profile.calibration_params()``), from the cache
        when a read-all was done, else read one by one. Names the vehicle does not have
        (PARAM_ERROR) are left out, so that the profile's defaults apply; a timeout raises."""
        out: dict[str, float] = {}
        for name in names:
            if name in self.cache:
                out[name] = self.cache[name].value
                continue
            try:
                out[name] = self.read(name)
            except ParamRejected:
                continue
        return out
