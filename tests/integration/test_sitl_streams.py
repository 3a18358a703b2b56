"""Telemetry of the SITL endpoint over real loopback UDP, read by a pymavlink client.

Rates are measured in vehicle time: every message is placed at the vehicle time of its own
timestamp, or (for messages without one) of the latest timestamped message before it.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from collections.abc import Iterator
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402

from sitl_bridge.server.client import UdpClient, serving  # noqa: E402

pytestmark = pytest.mark.integration

#: message id → requested rate [Hz]; all differ from the defaults where a default exists
REQUESTED_HZ = {
    30: 50.0, 105: 25.0, 26: 40.0, 11020: 50.0, 65: 10.0, 36: 50.0, 74: 5.0, 1: 2.0, 2: 4.0,
    252: 8.0,
}
NAMES = {0: "HEARTBEAT", 1: "SYS_STATUS", 2: "SYSTEM_TIME", 26: "SCALED_IMU", 30: "ATTITUDE",
         36: "SERVO_OUTPUT_RAW", 65: "RC_CHANNELS", 74: "VFR_HUD", 105: "HIGHRES_IMU",
         252: "NAMED_VALUE_INT", 11020: "AOA_SSA"}


def stamp_s(msg: Any) -> float | None:
    """Vehicle time a message carries, or None."""
    if hasattr(msg, "time_usec"):
        return float(msg.time_usec) / 1e6
    if hasattr(msg, "time_boot_ms"):
        return float(msg.time_boot_ms) / 1e3
    return None


def place(msgs: list[Any]) -> Iterator[tuple[float, Any]]:
    """(vehicle time, message) of each message after the first timestamped one."""
    now: float | None = None
    for msg in msgs:
        t = stamp_s(msg)
        now = t if t is not None else now
        if now is not None:
            yield now, msg


@pytest.fixture(scope="module")
def received() -> tuple[list[Any], float]:
    client = UdpClient()
    with serving(client, speedup=20.0, seed=3) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        for msg_id, hz in REQUESTED_HZ.items():
            client.set_interval(msg_id, hz)
        acks = []
        for _ in REQUESTED_HZ:
            ack = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == 511)
            assert ack is not None
            acks.append(ack.result)
        assert acks == [0] * len(REQUESTED_HZ)  # MAV_RESULT_ACCEPTED
        t_set = server.vehicle_time_s
        msgs = []
        deadline = time.monotonic() + 15.0
        while server.vehicle_time_s < t_set + 19.0 and time.monotonic() < deadline:
            msgs += client.collect(0.1)
    client.close()
    return msgs, t_set


def test_every_stream_at_the_requested_rate_in_vehicle_time(
        received: tuple[list[Any], float]) -> None:
    msgs, t_set = received
    start = math.ceil(t_set) + 1.5  # a whole number of periods of every stream
    span = 15.0
    counts = Counter(m.get_type() for t, m in place(msgs) if start <= t < start + span)
    expected = {"HEARTBEAT": 1.0, **{NAMES[k]: v for k, v in REQUESTED_HZ.items()}}
    for name, hz in expected.items():
        rate = counts[name] / span
        assert rate == pytest.approx(hz, rel=0.05), (name, counts[name])


def test_timestamps_advance_by_the_period(received: tuple[list[Any], float]) -> None:
    msgs, t_set = received
    for msg_id in (30, 105, 11020, 65, 36, 2, 252):  # rates dividing the 50 Hz sensor rate
        stamps = [stamp_s(m) for m in msgs if m.get_type() == NAMES[msg_id]]
        late = [t for t in stamps if t is not None and t > t_set + 1.0]
        steps = {round(b - a, 4) for a, b in zip(late, late[1:], strict=False)}
        assert steps == {round(1.0 / REQUESTED_HZ[msg_id], 4)}, NAMES[msg_id]


def test_values_are_those_of_a_trimmed_fixed_wing(received: tuple[list[Any], float]) -> None:
    msgs, _ = received
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1, 1)  # FIXED_WING
    imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
    scaled = [m for m in msgs if m.get_type() == "SCALED_IMU"]
    aoa = [m for m in msgs if m.get_type() == "AOA_SSA"]
    hud = [m for m in msgs if m.get_type() == "VFR_HUD"]
    assert sum(m.zacc for m in imu) / len(imu) == pytest.approx(-9.80665, rel=0.03)
    assert sum(m.zacc for m in scaled) / len(scaled) == pytest.approx(-1000, rel=0.03)
    assert 0.0 < sum(m.AOA for m in aoa) / len(aoa) < 8.0  # deg, trimmed at 80 ft/s
    assert sum(m.airspeed for m in hud) / len(hud) == pytest.approx(24.384, rel=0.02)
    rc = [m.chan2_raw for m in msgs if m.get_type() == "RC_CHANNELS"]
    assert set(rc) == {1500}  # stick neutral


def test_rate_faster_than_limit_is_denied_and_disable_works() -> None:
    client = UdpClient()
    with serving(client, speedup=20.0, standin=True):
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        client.set_interval(30, 1000.0)  # above MAX_RATE_HZ
        ack = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == 511)
        assert ack is not None and ack.result == 2  # DENIED
        client.set_interval(30, -1)
        ack = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == 511)
        assert ack is not None and ack.result == 0
        client.drain()
        later = client.collect(0.3)
        assert not [m for m in later if m.get_type() == "ATTITUDE"]
        assert [m for m in later if m.get_type() == "HIGHRES_IMU"]
    client.close()
