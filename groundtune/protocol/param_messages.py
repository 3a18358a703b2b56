"""What crosses the parameter client's boundary (:mod:`groundtune.protocol.params`).

The events it receives (:class:`ParamValue`, :class:`ParamError`: PARAM_VALUE and PARAM_ERROR
as received), the commands it asks the driver to send (:class:`SendParamSet`,
:class:`SendParamRead`, :class:`SendParamList`), the results it hands back
(:class:`ReadDone`, :class:`ReadAllDone`, :class:`WriteConfirmed`, :class:`OpFailed`), and how a
value travels in the float field of PARAM_SET and PARAM_VALUE.

Encodings (``Encoding``): ``"c_cast"`` (ArduPilot: the float field holds the value converted to
float) and ``"bytewise"`` (PX4: integer parameters carry their bits in the float field, and
``param_type`` must match the parameter's type): :func:`encode_value`, :func:`decode_value`;
:func:`values_match` says whether an echo confirms a write.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Literal

from groundtune.errors import GroundtuneError, ParamRejected, ParamTimeout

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
    "encode_value",
    "decode_value",
    "values_match",
    "PARAM_ERROR_REASONS",
    "INDEX_NONE",
]

Encoding = Literal["c_cast", "bytewise"]
ENCODINGS: tuple[str, ...] = ("c_cast", "bytewise")


class MavParamType:
    """MAV_PARAM_TYPE codes (common.xml)."""

    UINT8, INT8, UINT16, INT16, UINT32, INT32, UINT64, INT64, REAL32, REAL64 = range(1, 11)


_INT_RANGES: dict[int, tuple[int, int, str]] = {
    MavParamType.UINT8: (0, 2**8 - 1, "<B"),
    MavParamType.INT8: (-(2**7), 2**7 - 1, "<b"),
    MavParamType.UINT16: (0, 2**16 - 1, "<H"),
    MavParamType.INT16: (-(2**15), 2**15 - 1, "<h"),
    MavParamType.UINT32: (0, 2**32 - 1, "<I"),
    MavParamType.INT32: (-(2**31), 2**31 - 1, "<i"),
}

PARAM_ERROR_REASONS: dict[int, str] = {
    0: "no error",
    1: "parameter does not exist",
    2: "value out of range",
    3: "permission denied",
    4: "component not found",
    5: "parameter is read-only",
    6: "type unsupported",
    7: "type mismatch",
    8: "read failed",
}

INDEX_NONE = 65535  # param_index of a PARAM_VALUE that answers a PARAM_SET (-1 on the wire)


class ParamValueError(GroundtuneError, ValueError):
    """A value cannot be written as asked (NaN, outside the type's range, integer fraction)."""


# ---------------------------------------------------------------------------------------------
# Events (vehicle -> client), commands (client -> vehicle), results (client -> caller)


@dataclass(frozen=True, slots=True)
class ParamValue:
    """A PARAM_VALUE as received: ``wire_value`` is the raw float field."""

    name: str
    wire_value: float
    param_type: int
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class ParamError:
    """A PARAM_ERROR as received (``error`` is a MAV_PARAM_ERROR code)."""

    name: str
    index: int
    error: int


@dataclass(frozen=True, slots=True)
class SendParamSet:
    name: str
    wire_value: float
    param_type: int


@dataclass(frozen=True, slots=True)
class SendParamRead:
    name: str  # "" when reading by index
    index: int  # -1 when reading by name


@dataclass(frozen=True, slots=True)
class SendParamList:
    pass


Command = SendParamSet | SendParamRead | SendParamList


@dataclass(frozen=True, slots=True)
class ParamEntry:
    """One parameter as the vehicle reported it (decoded value)."""

    name: str
    value: float
    param_type: int
    index: int


@dataclass(frozen=True, slots=True)
class ReadDone:
    entry: ParamEntry


@dataclass(frozen=True, slots=True)
class ReadAllDone:
    params: dict[str, ParamEntry]
    count: int


@dataclass(frozen=True, slots=True)
class WriteConfirmed:
    """A write matched by its echo: ``value`` is the value the vehicle echoed."""

    name: str
    requested: float
    value: float
    tries: int


@dataclass(frozen=True, slots=True)
class OpFailed:
    """A read, read-all or write that ended in ``error`` (ParamTimeout or ParamRejected)."""

    kind: Literal["read", "read_all", "write"]
    name: str
    error: ParamTimeout | ParamRejected


Result = ReadDone | ReadAllDone | WriteConfirmed | OpFailed


# ---------------------------------------------------------------------------------------------
# Encodings


def _float32(x: float) -> float:
    value: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return value


def _check_int(name: str, value: float, param_type: int) -> int:
    lo, hi, _ = _INT_RANGES[param_type]
    if value != math.floor(value) or not lo <= value <= hi:
        raise ParamValueError(
            f"parameter {name}: {value!r} is not an integer in [{lo}, {hi}] (type {param_type})"
        )
    return int(value)


def encode_value(name: str, value: float, param_type: int, encoding: Encoding) -> float:
    """The float to put in PARAM_SET.param_value for ``value`` of type ``param_type``.

    Raises :class:`ParamValueError` for NaN/inf, a fraction or an out-of-range integer.
    """
    if encoding not in ENCODINGS:
        raise ParamValueError(f"unknown encoding {encoding!r}; valid: {', '.join(ENCODINGS)}")
    if not math.isfinite(value):
        raise ParamValueError(f"parameter {name}: cannot write non-finite value {value!r}")
    if param_type in _INT_RANGES:
        ivalue = _check_int(name, value, param_type)
        if encoding == "bytewise":
            fmt = _INT_RANGES[param_type][2]
            raw = struct.pack(fmt, ivalue).ljust(4, b"\x00" if ivalue >= 0 else b"\xff")
            wire: float = struct.unpack("<f", raw[:4])[0]
            return wire
        return float(ivalue)
    if param_type not in (MavParamType.REAL32, MavParamType.REAL64):
        raise ParamValueError(f"parameter {name}: unsupported param_type {param_type}")
    return _float32(value)


def decode_value(wire_value: float, param_type: int, encoding: Encoding) -> float:
    """The parameter value carried by PARAM_VALUE.param_value."""
    if encoding == "bytewise" and param_type in _INT_RANGES:
        raw = struct.pack("<f", wire_value)
        fmt = _INT_RANGES[param_type][2]
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, raw[:size])[0])
    return float(wire_value)


def values_match(echoed: float, requested: float, rtol: float) -> bool:
    """Whether an echo confirms a write: equal within ``rtol`` relative (exact for zero)."""
    return math.isclose(echoed, requested, rel_tol=rtol, abs_tol=0.0) or echoed == requested
