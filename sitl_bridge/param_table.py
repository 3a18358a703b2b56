"""The one table of the SITL's vehicle parameters, and how a value travels in MAVLink.

Every tunable the SITL exposes over MAVLink is declared once in :data:`PARAM_TABLE` (name of at
most 16 characters, MAVLink type, default, bounds, unit, description; :class:`ParamSpec`). The
wire: a param_id decoded (:func:`decode_param_id`), a value in the float field under the C-cast
encoding (ArduPilot's set_float, :func:`c_cast`) or the bytewise one (PX4,
:func:`bytewise_encode`, :func:`bytewise_decode`). The server that holds the values and decides
the protocol is :mod:`sitl_bridge.params`, which re-exports these names.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "MAX_NAME_LEN",
    "ParamType",
    "ParamErrorCode",
    "INT_TYPES",
    "KNOWN_WIRE_TYPES",
    "ParamSpec",
    "PARAM_TABLE",
    "decode_param_id",
    "to_float32",
    "bytewise_encode",
    "bytewise_decode",
    "c_cast",
]

#: Maximum length of a MAVLink parameter name (param_id char[16], no NUL when 16 long).
MAX_NAME_LEN = 16


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values used by the table."""

    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    REAL32 = 9


INT_TYPES = frozenset(
    {ParamType.UINT8, ParamType.INT8, ParamType.UINT16, ParamType.INT16, ParamType.UINT32,
     ParamType.INT32}
)
KNOWN_WIRE_TYPES = frozenset(int(t) for t in ParamType) | {7, 8, 10}  # + UINT64/INT64/REAL64


class ParamErrorCode(IntEnum):
    """MAV_PARAM_ERROR values (PARAM_ERROR.error)."""

    NO_ERROR = 0
    DOES_NOT_EXIST = 1
    VALUE_OUT_OF_RANGE = 2
    PERMISSION_DENIED = 3
    COMPONENT_NOT_FOUND = 4
    READ_ONLY = 5
    TYPE_UNSUPPORTED = 6
    TYPE_MISMATCH = 7
    READ_FAIL = 8


@dataclass(frozen=True)
class ParamSpec:
    """One row of the parameter table.

    Attributes
    ----------
    name : str
        MAVLink parameter name, at most 16 characters, upper case.
    ptype : ParamType
        MAVLink type of the value.
    default, minimum, maximum : float
        Default and inclusive bounds, in ``unit``.
    unit : str
        Unit of the value as it travels over MAVLink (deg, Hz, s, us, rad/rad, ...).
    description : str
        One line for ground-station users.
    """

    name: str
    ptype: ParamType
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str

    @property
    def is_integer(self) -> bool:
        """True for the integer MAVLink types."""
        return self.ptype in INT_TYPES


def _f(name: str, default: float, lo: float, hi: float, unit: str, text: str) -> ParamSpec:
    return ParamSpec(name, ParamType.REAL32, default, lo, hi, unit, text)


def _i(name: str, ptype: ParamType, default: int, lo: int, hi: int, unit: str,
       text: str) -> ParamSpec:
    return ParamSpec(name, ptype, float(default), float(lo), float(hi), unit, text)


_I16 = ParamType.INT16

#: The parameter table, in index order (PARAM_VALUE.param_index).
PARAM_TABLE: tuple[ParamSpec, ...] = (
    _f("SAS_KALPHA", 0.0, -5.0, 5.0, "rad/rad",
       "SAS angle-of-attack gain: delta_cmd = delta_trim + eta - KALPHA*(alpha-alpha_trim) - KQ*q"),
    _f("SAS_KQ", 0.0, -2.0, 2.0, "s", "SAS pitch-rate gain k_q [rad/(rad/s)]"),
    _i("RC2_MIN", _I16, 1000, 800, 2200, "us", "RC channel 2 (pitch stick) PWM at full push"),
    _i("RC2_TRIM", _I16, 1500, 800, 2200, "us", "RC channel 2 PWM at neutral stick"),
    _i("RC2_MAX", _I16, 2000, 800, 2200, "us", "RC channel 2 PWM at full pull (nose up)"),
    _f("STK_ELEV_MAX", 25.0, 1.0, 45.0, "deg",
       "elevator command asked by a full stick deflection (RC2 and MANUAL_CONTROL.x = +-1000)"),
    _i("SERVO2_MIN", _I16, 1000, 800, 2200, "us", "servo 2 (elevator) PWM at full TE down"),
    _i("SERVO2_TRIM", _I16, 1500, 800, 2200, "us", "servo 2 PWM at zero elevator deflection"),
    _i("SERVO2_MAX", _I16, 2000, 800, 2200, "us", "servo 2 PWM at full TE up"),
    _f("SERVO2_DEFL", 25.0, 1.0, 45.0, "deg",
       "elevator deflection at SERVO2_MAX/SERVO2_MIN (linkage calibration)"),
    _i("EXC_SHAPE", ParamType.INT8, 0, 0, 3, "",
       "onboard excitation shape: 0 multisine, 1 sweep, 2 3211, 3 doublet"),
    _f("EXC_AMP", 2.0, 0.0, 25.0, "deg", "onboard excitation peak amplitude (elevator command)"),
    _f("EXC_DUR", 10.0, 0.5, 120.0, "s", "onboard excitation duration"),
    _f("EXC_FMIN", 0.1, 0.01, 10.0, "Hz", "onboard excitation lowest frequency"),
    _f("EXC_FMAX", 2.0, 0.02, 25.0, "Hz", "onboard excitation highest frequency"),
    _f("EXC_GAP", 0.0, 0.0, 30.0, "s",
       "onboard excitation sign pair: 0 off; > 0 plays u, this gap, then -u as one maneuver"),
    _f("EXC_PRE", 0.0, 0.0, 120.0, "s",
       "onboard multisine pre-roll: 0 off; > 0 plays the period's last EXC_PRE s first"),
)

def decode_param_id(raw: str | bytes) -> str:
    """Decode a MAVLink param_id (char[16], NUL-terminated unless 16 long).

    Parameters
    ----------
    raw : str or bytes
        The field as pymavlink gives it.

    Returns
    -------
    str
        The name up to the first NUL, without surrounding whitespace.
    """
    text = raw.decode("ascii", errors="replace") if isinstance(raw, bytes) else raw
    return text.split("\x00", 1)[0].strip()


def to_float32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


_INT_RANGE = {ParamType.UINT8: (0, 255), ParamType.INT8: (-128, 127),
              ParamType.UINT16: (0, 65535), ParamType.INT16: (-32768, 32767),
              ParamType.UINT32: (0, 4294967295), ParamType.INT32: (-2147483648, 2147483647)}
_INT_FORMAT = {ParamType.UINT8: "<B", ParamType.INT8: "<b", ParamType.UINT16: "<H",
               ParamType.INT16: "<h", ParamType.UINT32: "<I", ParamType.INT32: "<i"}


def bytewise_encode(value: float, ptype: ParamType) -> float:
    """The PARAM_VALUE float field of ``value`` under bytewise encoding (PX4): an integer's
    bytes, zero-padded to 4, read as a little-endian float32; a REAL32 as itself."""
    if ptype not in _INT_FORMAT:
        return to_float32(value)
    raw = struct.pack(_INT_FORMAT[ptype], int(value)).ljust(4, b"\x00")
    return float(struct.unpack("<f", raw)[0])


def bytewise_decode(wire: float, ptype: ParamType) -> float:
    """Inverse of :func:`bytewise_encode`: the value carried by the float field ``wire``."""
    if ptype not in _INT_FORMAT:
        return to_float32(wire)
    raw = struct.pack("<f", wire)
    size = struct.calcsize(_INT_FORMAT[ptype])
    return float(struct.unpack(_INT_FORMAT[ptype], raw[:size])[0])


def c_cast(value: float, ptype: ParamType) -> float:
    """ArduPilot's set_float: integers rounded by ±0.01, truncated, constrained to the type."""
    if ptype not in _INT_RANGE:
        return to_float32(value)
    lo, hi = _INT_RANGE[ptype]
    nudged = value + (0.01 if value >= 0 else -0.01)
    return float(min(hi, max(lo, math.trunc(nudged))))
