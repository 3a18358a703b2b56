"""One record of a flight log (DataFlash, ULog) presented as a pymavlink message, so that
:class:`~groundtune.link.telemetry.Telemetry` reads a log exactly as it reads a tlog.

A record has a type name (the log's message or topic name), its fields as attributes, the
source system of the vehicle that wrote the log, and ``time_usec``: the record's own timestamp
in microseconds of vehicle time (the log's ``TimeUS`` or ``timestamp``). A logged parameter is
presented as PARAM_VALUE (``param_id``, ``param_value``, ``param_type`` REAL32) so that the
calibration parameters recorded in a log calibrate its replay.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["LogMessage", "param_message", "MAV_PARAM_TYPE_REAL32"]

MAV_PARAM_TYPE_REAL32 = 9


class LogMessage:
    """A log record with the interface :class:`Telemetry` uses of a pymavlink message."""

    __slots__ = ("_kind", "_fields", "_system")

    def __init__(self, kind: str, fields: Mapping[str, Any], system_id: int = 1) -> None:
        self._kind, self._fields, self._system = kind, dict(fields), system_id

    def get_type(self) -> str:
        return self._kind

    def get_srcSystem(self) -> int:  # noqa: N802  (pymavlink's name)
        return self._system

    def get_srcComponent(self) -> int:  # noqa: N802
        return 1

    def to_dict(self) -> dict[str, Any]:
        return {"mavpackettype": self._kind, **self._fields}

    def __getattr__(self, name: str) -> Any:
        try:
            return self._fields[name]
        except KeyError:
            raise AttributeError(f"{self._kind} record has no field {name!r}") from None

    def __repr__(self) -> str:
        return f"LogMessage({self._kind}, {self._fields})"


def param_message(name: str, value: float, system_id: int = 1) -> LogMessage:
    """A logged parameter as the PARAM_VALUE a live link would carry (decoded value)."""
    return LogMessage("PARAM_VALUE", {"param_id": name, "param_value": float(value),
                                      "param_type": MAV_PARAM_TYPE_REAL32}, system_id)
