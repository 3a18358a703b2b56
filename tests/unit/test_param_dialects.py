"""Parameter-protocol dialects of the personalities: PX4's bytewise encoding and strict types,
ArduPilot's C-cast without clamping, unknown names (sans-I/O ParamServer)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_bridge.params import (
    ParamErrorCode,
    ParamServer,
    ParamType,
    bytewise_decode,
    bytewise_encode,
)
from sitl_bridge.personalities import ARDUPLANE, PX4


def _bytes(x: float) -> bytes:
    return struct.pack("<f", x)


def test_bytewise_encoding_matches_px4_on_the_wire() -> None:
    # the notes: SYS_AUTOSTART 1030 arrives as 06 04 00 00; FW_PR_P 0.65 as 66 66 26 3f
    assert _bytes(bytewise_encode(1030, ParamType.INT32)) == bytes([0x06, 0x04, 0, 0])
    assert _bytes(bytewise_encode(0.65, ParamType.REAL32)) == bytes([0x66, 0x66, 0x26, 0x3F])
    assert _bytes(bytewise_encode(-1, ParamType.INT32)) == b"\xff\xff\xff\xff"
    assert bytewise_decode(struct.unpack("<f", bytes([0x06, 0x04, 0, 0]))[0],
                           ParamType.INT32) == 1030.0


def _nan_bits(v: int) -> bool:
    bits = v & 0xFFFFFFFF
    return (bits & 0x7F800000) == 0x7F800000 and (bits & 0x007FFFFF) != 0


@given(st.integers(-(2**31), 2**31 - 1).filter(lambda v: not _nan_bits(v)))
def test_bytewise_int32_round_trip(value: int) -> None:
    wire = bytewise_encode(value, ParamType.INT32)
    assert _bytes(wire) == struct.pack("<i", value)
    assert bytewise_decode(wire, ParamType.INT32) == float(value)


def _px4() -> ParamServer:
    return ParamServer(PX4.table, policy="px4")


def test_px4_types_must_match_and_nothing_is_clamped() -> None:
    p = _px4()
    ok = p.set("FW_ARSP_SCALE_EN", 0.0, int(ParamType.INT32))
    assert ok.accepted and p.get("FW_ARSP_SCALE_EN") == 0.0
    wrong = p.set("FW_ARSP_SCALE_EN", 1.0, int(ParamType.REAL32))
    assert not wrong.accepted and wrong.error is ParamErrorCode.TYPE_MISMATCH
    assert p.get("FW_ARSP_SCALE_EN") == 0.0
    assert p.set("FW_PR_P", 1.0, int(ParamType.INT32)).error is ParamErrorCode.TYPE_MISMATCH
    big = p.set("FW_PR_P", 25.0, int(ParamType.REAL32))  # documented max 1.0: not clamped
    assert big.accepted and p.get("FW_PR_P") == 25.0
    assert p.set("FW_NOPE", 1.0, 9).error is ParamErrorCode.DOES_NOT_EXIST
    assert p.set("FW_PR_P", math.nan, 9).error is ParamErrorCode.TYPE_MISMATCH


def test_px4_table_has_only_int32_and_real32() -> None:
    assert {s.ptype for s in PX4.table} == {ParamType.INT32, ParamType.REAL32}


def _ardu() -> ParamServer:
    return ParamServer(ARDUPLANE.table, policy="ardupilot")


def test_ardupilot_accepts_any_value_with_a_c_cast() -> None:
    p = _ardu()
    res = p.set("PTCH_RATE_P", 50.0, int(ParamType.REAL32))  # far outside 0.08..0.35
    assert res.accepted and p.get("PTCH_RATE_P") == 50.0
    # INT16: +-0.01 then truncation: 12.7 -> 12; -3.996 -> -4; 1e6 -> 32767 (type range)
    assert p.set("PTCH2SRV_RMAX_UP", 12.7).value == 12.0
    assert p.set("PTCH2SRV_RMAX_UP", -3.996).value == -4.0
    assert p.set("PTCH2SRV_RMAX_UP", 1e6).value == 32767.0
    assert p.set("RC2_REVERSED", 300.0).value == 127.0  # INT8
    # param_type is ignored (an integer type for a REAL32 parameter is fine)
    assert p.set("PTCH_RATE_D", 0.01, int(ParamType.INT32)).accepted
    # no ordering checks: RC2_MIN above RC2_TRIM is stored as asked
    assert p.set("RC2_MIN", 1600.0).accepted and p.get("RC2_MIN") == 1600.0


def test_ardupilot_refuses_non_finite_and_unknown() -> None:
    p = _ardu()
    before = p.get("PTCH_RATE_P")
    nan = p.set("PTCH_RATE_P", math.nan)
    assert not nan.accepted and nan.error is ParamErrorCode.VALUE_OUT_OF_RANGE
    assert p.get("PTCH_RATE_P") == before
    unknown = p.set("PTCH2SRV_P", 1.0)  # removed from ArduPilot: does not exist
    assert not unknown.accepted and unknown.error is ParamErrorCode.DOES_NOT_EXIST
    assert unknown.index == -1


def test_sitl_policy_still_refuses_out_of_range() -> None:
    p = ParamServer()
    assert p.set("SAS_KQ", 5.0).error is ParamErrorCode.VALUE_OUT_OF_RANGE
    with pytest.raises(ValueError, match="unknown parameter policy"):
        ParamServer(policy="mavros")


def test_tables_are_declared_once_and_fit_mavlink() -> None:
    for personality in (ARDUPLANE, PX4):
        names = [s.name for s in personality.table]
        assert len(names) == len(set(names))
        assert all(len(n) <= 16 and n == n.upper() for n in names)
        assert all(s.unit is not None and s.description for s in personality.table)
