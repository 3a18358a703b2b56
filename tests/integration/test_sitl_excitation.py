"""MANUAL_CONTROL stick and the onboard excitation command over real loopback UDP."""

from __future__ import annotations

import math
import os
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402

from sitl_bridge.server.client import UdpClient, serving  # noqa: E402

pytestmark = pytest.mark.integration

USER_1 = 31010


def manual_control(client: UdpClient, x: int) -> None:
    client.mav.manual_control_send(1, x, 0, 500, 0, 0)


def test_manual_control_x_moves_the_stick_and_the_elevator() -> None:
    client = UdpClient()
    with serving(client, speedup=5.0, seed=1) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        manual_control(client, 400)  # push 40 %: 0.4 * 25 deg of elevator command
        rc = client.wait_type("RC_CHANNELS", 2.0, lambda m: m.chan2_raw != 1500)
        assert rc is not None and rc.chan2_raw == 1500 - 200  # push = below trim
        assert server.sim.sensors().eta_rad == pytest.approx(math.radians(10.0), abs=1e-9)
        servo0 = server.sim.trim.delta_trim_rad
        # the elevator follows (TE down = below trim): wait for the actuator to settle
        client.collect(0.3)
        servo = client.wait_type("SERVO_OUTPUT_RAW", 1.0)
        assert servo is not None
        trim_pwm = 1500 - servo0 / math.radians(25.0) * 500
        assert servo.servo2_raw < trim_pwm - 50
        manual_control(client, 0)
        assert client.wait_type("RC_CHANNELS", 2.0, lambda m: m.chan2_raw == 1500) is not None
    client.close()


def events(msgs: list[Any]) -> list[tuple[str, Any]]:
    out = []
    for m in msgs:
        if m.get_type() == "STATUSTEXT" and m.text.startswith("EXC"):
            out.append(("text", m.text))
        elif m.get_type() == "NAMED_VALUE_INT" and m.name == "EXC_ID":
            out.append(("id", (m.time_boot_ms, m.value)))
    return out


def test_onboard_excitation_is_acknowledged_and_its_window_reported() -> None:
    client = UdpClient()
    with serving(client, speedup=10.0, seed=2) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        client.command_long(USER_1, 3, 2.0, 1.5, 0, 0)  # doublet, 2 deg, 1.5 s
        ack = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == USER_1)
        assert ack is not None and ack.result == 0
        msgs = client.collect(0.5)
        while server.sim.excitation_active:
            msgs += client.collect(0.1)
        msgs += client.collect(0.3)
        client.command_long(USER_1, 7)  # unknown shape code
        deny = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == USER_1)
        assert deny is not None and deny.result == 2  # DENIED
    client.close()
    ev = events(msgs)
    texts = [v for k, v in ev if k == "text"]
    assert texts[0] == "EXC START 1" and "EXC END 1" in texts
    ids = [v for k, v in ev if k == "id"]
    on = [t for t, v in ids if v == 1]
    assert on and all(v in (0, 1) for _, v in ids)
    window_s = (max(on) - min(on)) / 1000.0
    assert 1.5 - 0.11 <= window_s <= 1.5  # EXC_ID at 10 Hz while it plays
    stick = [m.chan2_raw for m in msgs if m.get_type() == "RC_CHANNELS"]
    assert min(stick) == 1500 - 40 and max(stick) == 1500 + 40  # ±2 deg of 25 deg = ±40 µs


def test_excitation_defaults_come_from_the_parameters() -> None:
    client = UdpClient()
    with serving(client, speedup=10.0, standin=True) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        client.mav.param_set_send(1, 1, b"EXC_SHAPE", 2, 2)
        client.mav.param_set_send(1, 1, b"EXC_DUR", 3.5, 9)
        assert client.wait_type("PARAM_VALUE", 1.0, lambda m: m.param_id == "EXC_DUR")
        client.command_long(USER_1, math.nan)  # everything from EXC_*
        ack = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == USER_1)
        assert ack is not None and ack.result == 0
        detail = client.wait_type("STATUSTEXT", 1.0, lambda m: m.text.startswith("EXC 1:"))
        assert detail is not None and "3211" in detail.text and "3.5s" in detail.text
        client.command_long(USER_1, 3)  # busy: denied
        busy = client.wait_type("COMMAND_ACK", 2.0, lambda m: m.command == USER_1)
        assert busy is not None and busy.result == 2
        assert server.vehicle.exc_id == 1
    client.close()


def _runs(values: list[int]) -> list[int]:
    """Run-length compressed: each run of equal values once."""
    return [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def _play_onboard(*args: float, ack_timeout_s: float = 2.0) -> list[Any]:
    """MAV_CMD_USER_1 with ``args`` to a 10x SITL, acknowledged; every message until the
    excitation has ended (and 0.3 s more)."""
    client = UdpClient()
    with serving(client, speedup=10.0, seed=3) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        client.command_long(USER_1, *args)
        ack = client.wait_type("COMMAND_ACK", ack_timeout_s, lambda m: m.command == USER_1)
        assert ack is not None and ack.result == 0
        msgs = client.collect(0.5)
        while server.sim.excitation_active:
            msgs += client.collect(0.1)
        msgs += client.collect(0.3)
    client.close()
    return msgs


def _marker_run_s(msgs: list[Any]) -> float:
    """Vehicle seconds between the first and last marker sample of maneuver 1."""
    on = [t for k, (t, v) in ((k, v) for k, v in events(msgs) if k == "id") if v == 1]
    return (max(on) - min(on)) / 1000.0


def test_onboard_excitation_with_param6_plays_the_sign_pair_as_one_maneuver() -> None:
    msgs = _play_onboard(3, 2.0, 1.5, 0, 0, 1.0)  # doublet, 2 deg, 1.5 s, gap 1 s
    texts = [v for k, v in events(msgs) if k == "text"]
    assert texts.count("EXC START 1") == 1 and "EXC END 1" in texts and "EXC START 2" not in texts
    assert any("pair gap 1s" in t for t in texts)
    window_s = _marker_run_s(msgs)
    assert 4.0 - 0.11 <= window_s <= 4.0  # 1.5 + 1 + 1.5 s, one marker run
    stick = [m.chan2_raw for m in msgs if m.get_type() == "RC_CHANNELS"]
    levels = _runs([s for s in _runs(stick) if s in (1460, 1500, 1540)])
    while levels and levels[0] == 1500:  # the collection starts at the ack (playing or not)
        levels = levels[1:]
    # +2 deg is a push (1460): the doublet (push, pull), the gap, then negated (pull, push)
    assert levels == [1460, 1540, 1500, 1540, 1460, 1500]


def test_onboard_excitation_with_param7_plays_the_pre_rolled_multisine_as_one_maneuver() -> None:
    # a 4-s multisine, pre-roll 1 s
    msgs = _play_onboard(0, 1.0, 4.0, 0.5, 2.0, 0, 1.0, ack_timeout_s=5.0)
    texts = [v for k, v in events(msgs) if k == "text"]
    assert texts.count("EXC START 1") == 1 and "EXC END 1" in texts
    assert any("pre-roll 1s" in t for t in texts)
    window_s = _marker_run_s(msgs)
    assert 5.0 - 0.11 <= window_s <= 5.0  # the pre-roll and the 4-s period, one marker run
