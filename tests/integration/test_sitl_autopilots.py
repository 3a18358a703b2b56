"""The ArduPlane and PX4 personalities over real loopback MAVLink (pymavlink client): modes,
RC override / MANUAL_CONTROL moving the elevator in SERVO_OUTPUT_RAW, the 40-Hz cadence,
parameters in each dialect."""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterator
from typing import Any

os.environ["MAVLINK20"] = "1"

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.server.client import UdpClient  # noqa: E402
from sitl_bridge.server.server import ServerConfig, SitlServer  # noqa: E402
from sitl_bridge.sim import Simulation  # noqa: E402

pytestmark = pytest.mark.integration

DO_SET_MODE, ARM_DISARM, ACCEPTED, DENIED = 176, 400, 0, 2
REAL32, INT32 = 9, 6


def _serve(autopilot: str, client: UdpClient, speedup: float = 4.0) -> SitlServer:
    sim = Simulation(SimConfig(autopilot=autopilot, safety_pilot=False), seed=1)
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", client.port), speedup=speedup),
                        sim=sim)
    server.start()
    return server


def _served(personality: str) -> Iterator[tuple[UdpClient, SitlServer]]:
    """A SITL of ``personality`` serving a loopback client that has seen its HEARTBEAT."""
    client = UdpClient()
    server = _serve(personality, client)
    try:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        yield client, server
    finally:
        server.stop()
        server.close()
        client.close()


@pytest.fixture()
def ardu() -> Iterator[tuple[UdpClient, SitlServer]]:
    yield from _served("arduplane")


@pytest.fixture()
def px4() -> Iterator[tuple[UdpClient, SitlServer]]:
    yield from _served("px4")


def _ack(client: UdpClient, command: int) -> Any:
    return client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == command)


def _heartbeat(client: UdpClient, pred: Any) -> Any:
    return client.wait_type("HEARTBEAT", 4.0, pred)


def _last(client: UdpClient, mtype: str, duration_s: float) -> list[Any]:
    return [m for m in client.collect(duration_s) if m.get_type() == mtype]


# ------------------------------------------------------------------ ArduPlane
def test_arduplane_heartbeat_and_modes(ardu: tuple[UdpClient, SitlServer]) -> None:
    client, _ = ardu
    hb = _heartbeat(client, lambda m: True)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (1, 3, 5)  # fixed wing, ArduPilot, FBWA
    assert hb.base_mode & 128 and hb.base_mode & 1  # armed, custom mode enabled
    client.command_long(DO_SET_MODE, 1, 0)  # MANUAL
    assert _ack(client, DO_SET_MODE).result == ACCEPTED
    assert _heartbeat(client, lambda m: m.custom_mode == 0) is not None
    client.command_long(DO_SET_MODE, 1, 2)  # STABILIZE: not flown by the surrogate
    assert _ack(client, DO_SET_MODE).result == DENIED
    client.command_long(ARM_DISARM, 0)  # disarm in flight without force: refused
    assert _ack(client, ARM_DISARM).result == DENIED
    assert _heartbeat(client, lambda m: m.custom_mode == 0).base_mode & 128


def test_arduplane_rc_override_in_manual_moves_servo2(ardu: tuple[UdpClient, SitlServer]
                                                       ) -> None:
    client, server = ardu
    client.mav.param_set_send(1, 1, b"RC_OVERRIDE_TIME", 1.0, REAL32)
    assert client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "RC_OVERRIDE_TIME")
    client.command_long(DO_SET_MODE, 1, 0)
    assert _ack(client, DO_SET_MODE).result == ACCEPTED
    ignore = [65535] * 6
    # 1540 us on RC2 in MANUAL: norm (1540 - 1500) / 400 = 0.1 -> SERVO2 1500 + 0.1 * 400 = 1540
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        t_last = server.vehicle_time_s  # before the send: the override arrives after it
        client.mav.rc_channels_override_send(1, 1, 65535, 1540, *ignore)
        time.sleep(0.05)
        if time.monotonic() > deadline - 0.3:
            client.drain()  # what came before the override took hold
    msgs = client.collect(0.1)
    rc = [m for m in msgs if m.get_type() == "RC_CHANNELS"]
    servo = [m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"]
    assert rc and all(m.chan2_raw == 1540 for m in rc)
    assert servo and all(m.servo2_raw == 1540 for m in servo)
    # the override expires RC_OVERRIDE_TIME (now 1 s of vehicle time) after the last message
    # (t_last is read before the last override is sent: the release comes 1 s after its
    # arrival, i.e. 1 s plus the link latency after t_last; read after the send, a loaded
    # machine once let the vehicle take the override before the test read the clock: 0.977 s)
    released = client.wait_type("RC_CHANNELS", 3.0, lambda m: m.chan2_raw == 1500)
    assert released is not None
    assert 0.98 <= released.time_boot_ms / 1000.0 - t_last <= 1.6
    assert client.wait_type("SERVO_OUTPUT_RAW", 1.0, lambda m: m.servo2_raw == 1500)


def test_arduplane_override_only_from_the_gcs_and_in_fbwa(ardu: tuple[UdpClient, SitlServer]
                                                           ) -> None:
    client, server = ardu
    other = UdpClient(source_system=200)
    try:
        other.conn.clients.add(server.udp_address)  # udpin: where to send
        other.conn.clients_last_alive[server.udp_address] = time.time()
        for _ in range(10):
            other.mav.rc_channels_override_send(1, 1, 65535, 1900, *[65535] * 6)
            time.sleep(0.02)
        time.sleep(0.3)
        assert server.counters()["rc_override_refused"] >= 5
        assert all(m.chan2_raw == 1500 for m in _last(client, "RC_CHANNELS", 0.2))
    finally:
        other.close()
    base = np.mean([m.servo2_raw for m in _last(client, "SERVO_OUTPUT_RAW", 0.3)])
    deadline = time.monotonic() + 1.0  # FBWA: a pull asks for pitch up -> elevator up
    while time.monotonic() < deadline:
        client.mav.rc_channels_override_send(1, 1, 65535, 1600, *[65535] * 6)
        time.sleep(0.05)
    pulled = max(m.servo2_raw for m in _last(client, "SERVO_OUTPUT_RAW", 0.3))
    assert pulled > base + 20


def test_arduplane_40hz_cadence_and_rate_limit(ardu: tuple[UdpClient, SitlServer]) -> None:
    client, _ = ardu
    att = _last(client, "ATTITUDE", 2.0)
    t_ms = np.array([m.time_boot_ms for m in att])
    steps = np.diff(t_ms)
    assert set(steps.tolist()) == {20, 40}  # on the 50-Hz loop ticks ...
    assert np.mean(steps == 40) == pytest.approx(0.25, abs=0.05)  # ... every fifth slot empty
    assert 1000.0 / np.mean(steps) == pytest.approx(40.0, abs=0.5)
    client.drain()
    client.set_interval(30, 50.0)
    msgs = client.collect(0.5)
    assert [m.result for m in msgs if m.get_type() == "COMMAND_ACK"] == [DENIED]
    assert any("message ID 30 too fast" in m.text for m in msgs if m.get_type() == "STATUSTEXT")
    client.set_interval(30, 40.0)
    assert _ack(client, 511).result == ACCEPTED
    aoa = _last(client, "AOA_SSA", 2.0)
    held = len({m.AOA for m in aoa}) / ((aoa[-1].time_usec - aoa[0].time_usec) / 1e6)
    assert 10.0 < held < 15.0  # a slow estimate: ~12.5 refreshes per second, 40 Hz stream


def test_arduplane_parameters(ardu: tuple[UdpClient, SitlServer]) -> None:
    client, server = ardu
    client.drain()
    client.mav.param_set_send(1, 1, b"PTCH_RATE_P", 50.0, REAL32)  # no clamping
    echo = client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "PTCH_RATE_P")
    assert echo is not None and echo.param_value == 50.0 and echo.param_index == 65535
    client.mav.param_set_send(1, 1, b"PTCH_RATE_P", 0.15, REAL32)
    assert client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "PTCH_RATE_P"
                            and abs(m.param_value - 0.15) < 1e-6)
    client.mav.param_set_send(1, 1, b"PTCH2SRV_RMAX_UP", 12.7, REAL32)  # INT16, C cast
    echo = client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "PTCH2SRV_RMAX_UP")
    assert echo.param_value == 12.0 and echo.param_type == 4
    assert server.sim.autopilot.gains.rmax_up_deg_s == 12.0
    client.drain()
    client.mav.param_set_send(1, 1, b"PTCH2SRV_P", 1.0, REAL32)  # gone from ArduPilot
    err = client.wait_type("PARAM_ERROR", 2.0)
    assert err is not None and err.error == 1  # DOES_NOT_EXIST
    assert not [m for m in client.collect(0.3) if m.get_type() == "PARAM_VALUE"
                and m.param_id == "PTCH2SRV_P"]


# ------------------------------------------------------------------ PX4
def test_px4_heartbeat_modes_and_manual_control(px4: tuple[UdpClient, SitlServer]) -> None:
    client, _ = px4
    hb = _heartbeat(client, lambda m: True)
    assert (hb.autopilot, hb.custom_mode, hb.base_mode) == (12, 7 << 16, 209)  # STABILIZED
    assert not _last(client, "AOA_SSA", 0.5)  # PX4 streams no angle of attack
    client.command_long(DO_SET_MODE, 1, 1)  # MANUAL
    assert _ack(client, DO_SET_MODE).result == ACCEPTED
    assert _heartbeat(client, lambda m: m.custom_mode == 1 << 16).base_mode == 193
    client.command_long(DO_SET_MODE, 1, 2)  # ALTCTL: not flown
    assert _ack(client, DO_SET_MODE).result == DENIED
    # airspeed scaling off (bytewise INT32 0), so that s = 1 whatever the speed does
    zero_bits = struct.unpack("<f", struct.pack("<i", 0))[0]
    client.mav.param_set_send(1, 1, b"FW_ARSP_SCALE_EN", zero_bits, INT32)
    assert client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "FW_ARSP_SCALE_EN")
    # MANUAL: u = -stick * FW_MAN_P_SC + TRIM_PITCH s^2; x = -100 -> stick -0.1, s = 1
    # -> u = 0.1 + 0.15 -> PWM 1500 + 0.25 * 500 = 1625
    client.mav.manual_control_send(1, -100, 0, 500, 0, 0)
    time.sleep(0.05)
    client.drain()
    msgs = client.collect(0.2)
    servo = [m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"]
    assert len(servo) >= 3 and all(m.servo2_raw == 1625 for m in servo), [
        m.servo2_raw for m in servo]
    status = [m for m in msgs if m.get_type() == "ACTUATOR_OUTPUT_STATUS"]
    same = [a for a in status if a.time_usec == servo[0].time_usec]
    assert same and same[0].actuator[1] == servo[0].servo2_raw


def test_px4_stabilized_follows_the_stick(px4: tuple[UdpClient, SitlServer]) -> None:
    client, server = px4
    base = np.mean([m.servo2_raw for m in _last(client, "SERVO_OUTPUT_RAW", 0.3)])
    theta0 = np.mean([m.pitch for m in _last(client, "ATTITUDE", 0.2)])
    for _ in range(25):  # x = -200: pitch setpoint +5 deg above FW_PSP_OFF
        client.mav.manual_control_send(1, -200, 0, 500, 0, 0)
        time.sleep(0.04)
    peak = max(m.servo2_raw for m in _last(client, "SERVO_OUTPUT_RAW", 0.2))
    assert peak > base + 10
    client.drain()
    theta = np.mean([m.pitch for m in _last(client, "ATTITUDE", 0.3)])
    assert np.degrees(theta - theta0) > 2.0
    client.command_long(ARM_DISARM, 0)
    assert _ack(client, ARM_DISARM).result == DENIED
    assert server.sim.autopilot.armed


def test_px4_bytewise_parameters(px4: tuple[UdpClient, SitlServer]) -> None:
    client, server = px4
    client.drain()
    client.mav.param_request_read_send(1, 1, b"FW_ARSP_SCALE_EN", -1)
    msg = client.wait_type("PARAM_VALUE", 2.0)
    assert msg.param_type == INT32 and struct.pack("<f", msg.param_value) == b"\x01\0\0\0"
    zero_bits = struct.unpack("<f", struct.pack("<i", 0))[0]
    client.mav.param_set_send(1, 1, b"FW_ARSP_SCALE_EN", zero_bits, INT32)
    echo = client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "FW_ARSP_SCALE_EN")
    assert struct.pack("<f", echo.param_value) == b"\0\0\0\0"
    assert echo.param_index == [s.name for s in server.params.specs].index("FW_ARSP_SCALE_EN")
    assert server.sim.autopilot.gains.scale_en is False
    client.drain()  # wrong type (REAL32 for an INT32) and unknown names: no reply at all
    client.mav.param_set_send(1, 1, b"FW_ARSP_SCALE_EN", 1.0, REAL32)
    client.mav.param_set_send(1, 1, b"FW_NOT_THERE", 1.0, REAL32)
    replies = [m for m in client.collect(0.6) if m.get_type() in ("PARAM_VALUE", "PARAM_ERROR")]
    assert replies == []
    assert server.params.get("FW_ARSP_SCALE_EN") == 0.0
    client.mav.param_set_send(1, 1, b"FW_PR_P", 0.65, REAL32)
    echo = client.wait_type("PARAM_VALUE", 2.0, lambda m: m.param_id == "FW_PR_P")
    assert struct.pack("<f", echo.param_value) == bytes([0x66, 0x66, 0x26, 0x3F])
    client.command_long(520, 1)
    version = client.wait_type("AUTOPILOT_VERSION", 2.0)
    assert version.capabilities & 16 and not version.capabilities & 131072
