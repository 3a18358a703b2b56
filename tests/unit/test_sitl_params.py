"""Unit tests of the SITL parameter table, the sans-I/O parameter server and the PWM mappings."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_bridge.params import (
    PARAM_TABLE,
    ParamErrorCode,
    ParamFileError,
    ParamServer,
    ParamType,
    decode_param_id,
    parse_param_text,
)
from sitl_bridge.server.mapping import angle_to_pwm, manual_x_to_eta, pwm_to_angle, stick_pwm

REQUIRED = {"SAS_KALPHA", "SAS_KQ", "RC2_MIN", "RC2_TRIM", "RC2_MAX", "SERVO2_MIN",
            "SERVO2_TRIM", "SERVO2_MAX", "STK_ELEV_MAX", "SERVO2_DEFL", "EXC_SHAPE", "EXC_AMP",
            "EXC_DUR", "EXC_FMIN", "EXC_FMAX"}
CONTRACT_DEFAULTS = {"RC2_MIN": 1000, "RC2_TRIM": 1500, "RC2_MAX": 2000, "SERVO2_MIN": 1000,
                     "SERVO2_TRIM": 1500, "SERVO2_MAX": 2000, "STK_ELEV_MAX": 25.0,
                     "SERVO2_DEFL": 25.0}


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def test_table_rows_are_valid_and_match_the_contract() -> None:
    names = [s.name for s in PARAM_TABLE]
    assert len(names) == len(set(names))
    assert REQUIRED <= set(names)
    for spec in PARAM_TABLE:
        assert len(spec.name) <= 16 and spec.name == spec.name.upper()
        assert spec.minimum <= spec.default <= spec.maximum, spec.name
        assert spec.description
    server = ParamServer()
    for name, value in CONTRACT_DEFAULTS.items():
        assert server.get(name) == value
    assert server.spec("SAS_KQ").ptype is ParamType.REAL32
    assert server.spec("RC2_TRIM").is_integer


@given(st.floats(-2.0, 2.0))
def test_in_range_value_is_stored_as_float32(value: float) -> None:
    server = ParamServer()
    result = server.set("SAS_KQ", value, int(ParamType.REAL32))
    assert result.accepted and result.error is ParamErrorCode.NO_ERROR
    assert server.get("SAS_KQ") == f32(value)


@given(st.one_of(st.floats(2.0001, 1e30), st.floats(-1e30, -2.0001),
                 st.sampled_from([math.nan, math.inf, -math.inf])))
def test_out_of_range_or_non_finite_is_refused_and_unchanged(value: float) -> None:
    server = ParamServer()
    server.set("SAS_KQ", 0.5)
    before = server.as_dict()
    result = server.set("SAS_KQ", value)
    assert not result.accepted
    assert result.error is ParamErrorCode.VALUE_OUT_OF_RANGE
    assert result.value == 0.5 and server.as_dict() == before


def test_unknown_name_changes_nothing() -> None:
    server = ParamServer()
    before = server.as_dict()
    result = server.set(b"NOT_A_PARAM\x00\x00\x00\x00\x00", 1.0)
    assert (result.accepted, result.index, result.value) == (False, -1, None)
    assert result.error is ParamErrorCode.DOES_NOT_EXIST
    assert server.as_dict() == before


def test_wrong_type_is_refused() -> None:
    server = ParamServer()
    bad_int = server.set("RC2_TRIM", 1500.5)
    assert bad_int.error is ParamErrorCode.TYPE_MISMATCH and server.get("RC2_TRIM") == 1500
    int_type_for_float = server.set("SAS_KQ", 1.0, int(ParamType.INT32))
    assert int_type_for_float.error is ParamErrorCode.TYPE_MISMATCH
    assert server.get("SAS_KQ") == 0.0
    ok = server.set("RC2_TRIM", 1510.0, int(ParamType.REAL32))  # C-cast, pymavlink default type
    assert ok.accepted and server.get("RC2_TRIM") == 1510


def test_pwm_ordering_is_kept() -> None:
    server = ParamServer()
    refused = server.set("RC2_TRIM", 2000.0)  # equal to RC2_MAX
    assert not refused.accepted and server.get("RC2_TRIM") == 1500
    assert server.set("SERVO2_MIN", 1100.0).accepted


def test_decode_param_id_handles_16_chars_without_nul() -> None:
    assert decode_param_id(b"ABCDEFGHIJKLMNOP") == "ABCDEFGHIJKLMNOP"
    assert decode_param_id("SAS_KQ\x00\x00junk") == "SAS_KQ"


def test_file_round_trip_and_errors(tmp_path: pytest.TempPathFactory) -> None:
    path = tmp_path / "p.parm"  # type: ignore[operator]
    server = ParamServer()
    server.set("SAS_KALPHA", -0.04)
    server.set("RC2_MAX", 1900.0)
    server.save(path)
    loaded = ParamServer()
    loaded.load(path)
    assert loaded.as_dict() == server.as_dict()
    assert parse_param_text("# c\nSAS_KQ 0.1\nEXC_DUR\t5\n") == {"SAS_KQ": 0.1, "EXC_DUR": 5.0}
    path.write_text("SAS_KQ,0.3\nSAS_KALPHA,99\n")  # type: ignore[attr-defined]
    with pytest.raises(ParamFileError, match="SAS_KALPHA"):
        loaded.load(path)
    assert loaded.get("SAS_KQ") == server.get("SAS_KQ")  # all or nothing
    path.write_text("SAS_KQ\n")  # type: ignore[attr-defined]
    with pytest.raises(ParamFileError, match=":1:"):
        loaded.load(path)


def test_stick_mapping_matches_the_contract_formula() -> None:
    server = ParamServer()
    full = math.radians(25.0)
    assert stick_pwm(-full, server) == 2000  # full pull = nose up = PWM above trim
    assert stick_pwm(full, server) == 1000
    assert stick_pwm(0.0, server) == 1500
    server.set("RC2_MAX", 1900.0)  # asymmetric spans
    assert stick_pwm(-full / 2, server) == 1700
    assert stick_pwm(full / 2, server) == 1250
    assert manual_x_to_eta(400, server) == pytest.approx(0.4 * full)
    assert manual_x_to_eta(5000, server) == pytest.approx(full)


@given(st.floats(-0.43, 0.43), st.integers(900, 1400), st.integers(1450, 1550),
       st.integers(1600, 2100))
def test_pwm_inverse_within_half_a_microsecond(angle: float, lo: int, trim: int, hi: int) -> None:
    pwm = angle_to_pwm(angle, lo, trim, hi, 25.0)
    back = pwm_to_angle(pwm, lo, trim, hi, 25.0)
    step = math.radians(25.0) / min(hi - trim, trim - lo)
    clamped = max(-math.radians(25.0), min(math.radians(25.0), angle))
    assert abs(back - clamped) <= 0.5 * step + 1e-12


def test_excitation_command_arguments_and_defaults() -> None:
    from sitl_bridge.server.excitation import make_spec

    server = ParamServer()
    spec = make_spec([math.nan] * 5, server)  # all from EXC_*
    assert (spec.shape, spec.duration_s, spec.f_min_hz, spec.f_max_hz) == (
        "multisine", 10.0, 0.1, 2.0)  # exact decimals although EXC_FMIN is float32
    assert spec.amplitude_rad == pytest.approx(math.radians(2.0))
    spec = make_spec([3, f32(1.5), 4, f32(0.2), 0], server)  # float32 as COMMAND_LONG carries
    assert (spec.shape, spec.duration_s, spec.f_min_hz, spec.f_max_hz) == ("doublet", 4.0, 0.2,
                                                                          2.0)
    for bad in ([9], [0, 30.0], [0, 2, 10, 3.0, 1.0]):
        with pytest.raises(ValueError):
            make_spec([*bad, *([math.nan] * (5 - len(bad)))], server)
