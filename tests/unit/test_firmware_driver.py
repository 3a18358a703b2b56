"""The firmware servers' pure parts: airframe driver, servo mapping, frame bookkeeping, framing."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.firmware.airframe_driver import (  # noqa: E402
    AirframeDriver,
    DriverOptions,
    NoiseSpec,
    SurfaceCommand,
    euler_to_quaternion,
    surfaces_from_normalized,
)
from sitl_bridge.firmware.ardupilot_json import (  # noqa: E402
    FirmwareProtocolError,
    FrameTracker,
    ServoChannel,
    decode_servo_packet,
    encode_servo_packet,
    parse_parm,
)
from sitl_bridge.firmware.px4_hil import MavlinkStreamDecoder, decode_actuator_controls  # noqa: E402
from sitl_bridge.model._jit import HAVE_NUMBA  # noqa: E402

G = 9.80665


def trim_command(d: AirframeDriver, **changes: float) -> SurfaceCommand:
    base = SurfaceCommand(d.trim.delta_trim_rad, 0.0, 0.0, d.trim.throttle)
    return base._replace(**changes)


def test_trimmed_start_stays_level_with_level_specific_force() -> None:
    d = AirframeDriver()
    s = d.state
    theta = d.trim.alpha_rad
    assert s.accel_m_s2 == pytest.approx((G * math.sin(theta), 0.0, -G * math.cos(theta)),
                                         abs=1e-6)
    for _ in range(800):
        s = d.step(trim_command(d))
    assert s.time_s == pytest.approx(2.0)
    assert s.euler_rad[1] == pytest.approx(theta, abs=2e-4)
    assert s.position_ned_m[0] == pytest.approx(2.0 * d.trim.airspeed_m_s, rel=1e-3)
    assert s.position_ned_m[2] == pytest.approx(0.0, abs=0.05)


@pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled path needs numba")
def test_compiled_and_pure_paths_agree() -> None:
    cfg = SimConfig()
    fast = AirframeDriver(cfg, DriverOptions(fast=True))
    pure = AirframeDriver(cfg, DriverOptions(fast=False))
    cmd = trim_command(fast, elevator_rad=fast.trim.delta_trim_rad - 0.05, aileron_rad=0.02,
                       rudder_rad=-0.01)
    for _ in range(120):
        a, b = fast.step(cmd), pure.step(cmd)
    assert np.allclose(fast.true_state, pure.true_state, rtol=1e-9, atol=1e-9)
    for name in ("accel_m_s2", "gyro_rad_s", "velocity_ned_m_s", "mag_gauss", "quaternion"):
        assert np.allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-9), name
    assert a.abs_pressure_pa == pytest.approx(b.abs_pressure_pa, rel=1e-12)


def test_noise_is_seeded_sized_and_restarts_with_reset() -> None:
    noise = NoiseSpec(gyro_rad_s=(0.01, 0.01, 0.01))
    one = AirframeDriver(options=DriverOptions(noise=noise, seed=5))
    two = AirframeDriver(options=DriverOptions(noise=noise, seed=5))
    first = [one.step(trim_command(one)).gyro_rad_s[1] for _ in range(2000)]
    assert first == [two.step(trim_command(two)).gyro_rad_s[1] for _ in range(2000)]
    assert float(np.std(first)) == pytest.approx(0.01, rel=0.1)
    one.reset()
    assert [one.step(trim_command(one)).gyro_rad_s[1] for _ in range(50)] == first[:50]
    other = AirframeDriver(options=DriverOptions(noise=noise, seed=6))
    assert other.step(trim_command(other)).gyro_rad_s[1] != first[0]


def test_ground_start_waits_for_arming_then_runs_to_trim_speed() -> None:
    d = AirframeDriver(options=DriverOptions(start="ground", step_s=0.004))
    for _ in range(100):
        s = d.step(trim_command(d, armed=False))
    assert d.phase == "ground" and s.velocity_ned_m_s == (0.0, 0.0, 0.0)
    assert s.diff_pressure_pa == 0.0 and s.altitude_m == pytest.approx(304.8)
    n = 0
    while d.phase != "flight":
        s = d.step(trim_command(d))
        assert s.accel_m_s2[0] == pytest.approx(4.0 * math.cos(d.trim.alpha_rad)
                                                + G * math.sin(d.trim.alpha_rad), abs=1e-6) \
            or d.phase == "flight"
        n += 1
    assert n * 0.004 == pytest.approx(d.trim.airspeed_m_s / 4.0, abs=0.005)
    run_m = 0.5 * 4.0 * (d.trim.airspeed_m_s / 4.0) ** 2
    assert s.position_ned_m[0] == pytest.approx(run_m, rel=0.01)
    assert s.airspeed_m_s == pytest.approx(d.trim.airspeed_m_s, abs=1e-6)


def test_elevator_follows_delay_then_lag_and_rate_limit() -> None:
    cfg = SimConfig()
    d = AirframeDriver(cfg, DriverOptions(step_s=0.001))
    de0 = d.trim.delta_trim_rad
    big = trim_command(d, elevator_rad=de0 + 1.0)  # far beyond the limit: rate-limited
    d.step(big)
    steps_delay = math.ceil(cfg.transport_delay_s / 0.001 - 1e-9)
    for _ in range(steps_delay - 1):
        d.step(big)
    assert d.surfaces_rad[0] == pytest.approx(de0, abs=1e-9)  # still inside the delay
    for _ in range(10):
        d.step(big)
    moved = d.surfaces_rad[0] - de0
    assert moved == pytest.approx(10 * 0.001 * cfg.elevator_rate_limit_rad_s, rel=0.05)


def test_aileron_lag_reaches_63_percent_after_tau() -> None:
    cfg = SimConfig()
    d = AirframeDriver(cfg, DriverOptions(step_s=0.001))
    cmd = trim_command(d, aileron_rad=0.02)  # small: no rate limit
    n_delay = math.ceil(cfg.transport_delay_s / 0.001 - 1e-9)
    for _ in range(n_delay + round(cfg.actuator_tau_s / 0.001)):
        d.step(cmd)
    assert d.surfaces_rad[1] == pytest.approx(0.02 * (1 - math.exp(-1.0)), rel=0.06)


def test_turbulence_moves_the_air_not_the_ground_speed_alone() -> None:
    d = AirframeDriver(SimConfig(turbulence_w20_m_s=5.0), DriverOptions(seed=2))
    rows = [d.step(trim_command(d)) for _ in range(400)]
    ground = [math.hypot(*s.velocity_ned_m_s[:2]) for s in rows]
    air = [s.airspeed_m_s for s in rows]
    assert max(abs(a - g) for a, g in zip(air, ground, strict=True)) > 0.05


def test_surfaces_from_normalized_signs_and_trim_hold() -> None:
    d = AirframeDriver()
    cfg, trim = d.config, d.trim
    up = surfaces_from_normalized(1.0, 1.0, 1.0, 0.5, trim, cfg)
    assert up.elevator_rad == pytest.approx(trim.delta_trim_rad - cfg.elevator_limit_rad)
    assert up.aileron_rad == pytest.approx(-cfg.elevator_limit_rad)  # roll right: right TE up
    assert up.rudder_rad == pytest.approx(-cfg.elevator_limit_rad)  # yaw right: TE right
    hold = surfaces_from_normalized(None, None, None, None, trim, cfg)
    assert hold == SurfaceCommand(trim.delta_trim_rad, 0.0, 0.0, trim.throttle, True)
    raw = surfaces_from_normalized(0.0, 0.0, 0.0, 0.0, trim, cfg, mechanical_trim=False)
    assert raw.elevator_rad == 0.0


@given(st.floats(-3.0, 3.0), st.floats(-1.4, 1.4), st.floats(-3.0, 3.0))
def test_quaternion_rotates_like_the_euler_dcm(roll: float, pitch: float, yaw: float) -> None:
    w, x, y, z = euler_to_quaternion(roll, pitch, yaw)
    q_dcm = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    assert np.allclose(q_dcm, rz @ ry @ rx, atol=1e-12)


@given(st.integers(1100, 1900))
def test_servo_channel_is_monotonic_and_reversible(pwm: int) -> None:
    ch = ServoChannel(1, 1100, 1900, 1500)
    rev = ServoChannel(1, 1100, 1900, 1500, reversed=True)
    v = ch.surface(pwm)
    assert v is not None and -1.0 <= v <= 1.0
    assert rev.surface(pwm) == -v
    assert ch.surface(min(pwm + 1, 1900)) >= v  # type: ignore[operator]
    assert ch.surface(1900) == 1.0 and ch.surface(1100) == -1.0 and ch.surface(1500) == 0.0
    assert ch.surface(0) is None and ch.throttle(0) is None


def test_frame_tracker_rules() -> None:
    t = FrameTracker()
    kinds = [t.classify(c) for c in (0, 1, 1, 2, 6, 7, 3, 4)]
    assert kinds == ["new", "new", "repeat", "new", "gap", "new", "restart", "new"]
    assert (t.frames, t.repeats, t.gaps, t.missed, t.restarts) == (7, 1, 1, 3, 1)


def test_servo_packets_round_trip_and_bad_ones_are_named() -> None:
    for n in (16, 32):
        pkt = decode_servo_packet(encode_servo_packet(42, tuple(range(1000, 1000 + n))))
        assert pkt.frame_count == 42 and len(pkt.pwm) == n and pkt.pwm[-1] == 999 + n
    with pytest.raises(FirmwareProtocolError, match="18458"):
        decode_servo_packet(b"\x01\x02" + bytes(38))
    with pytest.raises(FirmwareProtocolError, match="40 bytes"):
        decode_servo_packet(encode_servo_packet(1, (0,) * 16)[:-1])


def test_parse_parm_reads_comments_and_commas_and_rejects_junk() -> None:
    params = parse_parm("# c\nSERVO2_FUNCTION 19\nARSPD_OFFSET,2013 # trailing\n\n")
    assert params == {"SERVO2_FUNCTION": 19.0, "ARSPD_OFFSET": 2013.0}
    with pytest.raises(FirmwareProtocolError, match=":2:"):
        parse_parm("A 1\nB two\n", "x.parm")


def test_stream_decoder_finds_frames_split_anywhere_and_skips_garbage() -> None:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ctrl = [0.1 * i for i in range(16)]
    frames = b"".join(mav.hil_actuator_controls_encode(4000 * k, ctrl, 129, 1).pack(mav)
                      for k in (1, 2, 3))
    bad = bytearray(mav.hil_actuator_controls_encode(9, ctrl, 1, 1).pack(mav))
    bad[-1] ^= 0xFF  # CRC broken
    one = len(frames) // 3
    stream = b"\x00\xfdjunk" + frames[:one] + bytes(bad) + frames[one:]
    dec = MavlinkStreamDecoder()
    got = [m for i in range(len(stream)) for m in dec.feed(stream[i:i + 1])]
    times = [decode_actuator_controls(p).time_usec for mid, p in got if mid == 93]
    assert times == [4000, 8000, 12000]  # fed byte by byte; the broken frame dropped
    acts = [decode_actuator_controls(p) for mid, p in got if mid == 93]
    assert acts[-1].controls == pytest.approx(ctrl, abs=1e-6) and acts[-1].armed
    assert dec.errors > 0


CORE_FILES = ("airframe_driver.py", "signals.py", "_compiled.py", "ardupilot_json.py")
FORBIDDEN = {"pymavlink", "rerun", "socket", "asyncio", "time", "threading", "mavsdk",
             "subprocess"}


@pytest.mark.parametrize("name", CORE_FILES)
def test_firmware_core_imports_no_io(name: str) -> None:
    """The shared core and the JSON protocol are pure: no sockets, clocks or MAVLink."""
    import ast
    from pathlib import Path

    import sitl_bridge.firmware as pkg

    path = Path(pkg.__file__).parent / name
    roots: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    assert not roots & FORBIDDEN, f"{name} imports {sorted(roots & FORBIDDEN)}"


def test_departure_puts_it_back_in_trimmed_flight_and_is_counted() -> None:
    d = AirframeDriver()
    dive = SurfaceCommand(0.0, 0.4, 0.4, 0.0)  # full aileron and rudder: a spiral dive
    for _ in range(400 * 20):
        s = d.step(dive)
        if d.departures:
            break
    assert d.departures == 1 and d.last_departure is not None
    assert "pitch" in d.last_departure or "airspeed" in d.last_departure
    assert s.airspeed_m_s == pytest.approx(d.trim.airspeed_m_s)
    assert s.euler_rad[1] == pytest.approx(d.trim.alpha_rad)
    assert all(math.isfinite(v) for v in d.true_state)
    assert -math.pi <= s.euler_rad[0] <= math.pi and -math.pi <= s.euler_rad[2] <= math.pi
