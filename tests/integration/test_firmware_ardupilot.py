"""The ArduPilot JSON physics server over real loopback UDP, driven by a fake ArduPlane.

The fake (tests/integration/fake_ardupilot.py) is written from ArduPilot's documented packet
format; the server is the real one (socket, session, nonlinear airframe) in a thread, bound to
an ephemeral port.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fake_ardupilot import FakeArduPilot, neutral_pwm, parse_reply, servo_packet

from sitl_bridge.config import SimConfig
from sitl_bridge.firmware.airframe_driver import AirframeDriver, DriverOptions
from sitl_bridge.firmware.ardupilot_json import ArduPilotSession, ServoMap, parse_parm
from sitl_bridge.firmware.ardupilot_server import (
    ArduPilotPhysicsServer,
    default_parm_path,
    load_parm,
)

pytestmark = pytest.mark.integration

G = 9.80665
DT = 0.0025
TRIM_THROTTLE_PWM = 1315  # the model's trim throttle 0.315 through SERVO3 1000-2000


class Running:
    """A server thread, its session, the log lines it printed, a fake firmware client."""

    def __init__(self, session: ArduPilotSession) -> None:
        self.session = session
        self.lines: list[str] = []
        self.server = ArduPilotPhysicsServer(session, port=0, log=self.lines.append)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, args=(self.stop,), daemon=True)
        self.thread.start()
        self.fw = FakeArduPilot(self.server.address)

    def close(self) -> None:
        self.stop.set()
        self.server.wake()
        self.thread.join(5.0)
        assert not self.thread.is_alive()
        self.server.close()
        self.fw.close()


def make_session(parm: Path | None = None, **opts: object) -> ArduPilotSession:
    params, _ = load_parm(str(parm) if parm else None)
    driver = AirframeDriver(SimConfig(), DriverOptions(step_s=DT, **opts))  # type: ignore[arg-type]
    return ArduPilotSession(driver, ServoMap.from_params(params))


@pytest.fixture
def running() -> Iterator[Running]:
    r = Running(make_session())
    yield r
    r.close()


def level_pwm(channels: int = 16) -> list[int]:
    return neutral_pwm(channels, throttle=TRIM_THROTTLE_PWM)


def test_both_packet_layouts_are_answered(running: Running) -> None:
    s16 = running.fw.exchange(level_pwm(16))
    s32 = running.fw.exchange(level_pwm(32))
    assert s16 is not None and s32 is not None
    assert s32["timestamp"] == pytest.approx(s16["timestamp"] + DT, abs=1e-9)
    stats = running.session.stats()
    assert stats["packets_16ch"] == 1 and stats["packets_32ch"] == 1
    # the 32-channel layout carries the elevator on the same channel: same response
    pwm = level_pwm(32)
    pwm[1] = 1800
    for _ in range(40):
        state = running.fw.exchange(pwm)
    assert state is not None and state["imu"]["gyro"][1] > 0.05  # nose up


def test_reply_schema_and_frames_in_level_flight(running: Running) -> None:
    running.fw.sock.sendto(servo_packet(0, level_pwm()), running.server.address)
    raw = running.fw.receive()
    assert raw is not None
    text = raw.decode()
    assert text.startswith("\n") and text.endswith("\n")
    assert text.index('"velocity"') == text.rindex('"velocity"')  # no key inside another
    state = parse_reply(raw)
    assert state["timestamp"] == pytest.approx(DT, abs=1e-9)
    roll, pitch, yaw = state["attitude"]
    assert pitch == pytest.approx(math.radians(2.3286), abs=1e-3)  # trim α = θ
    ax, ay, az = state["imu"]["accel_body"]
    assert ax == pytest.approx(G * math.sin(pitch), abs=2e-3)
    assert ay == pytest.approx(0.0, abs=1e-6)
    assert az == pytest.approx(-G * math.cos(pitch), abs=2e-3)
    assert state["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    assert state["velocity"] == pytest.approx([24.384, 0.0, 0.0], abs=1e-3)
    assert state["position"] == pytest.approx([24.384 * DT, 0.0, 0.0], abs=1e-4)
    assert state["airspeed"] == pytest.approx(24.384, abs=1e-3)
    w, x, y, z = state["quaternion"]
    assert (w, x, y, z) == pytest.approx(
        (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0), abs=1e-7)


@pytest.mark.parametrize(("channel", "axis"), [(0, 0), (1, 1), (3, 2)])
def test_servo_outputs_drive_the_surfaces_with_firmware_signs(running: Running, channel: int,
                                                              axis: int) -> None:
    """Higher PWM: aileron → roll right (+p), elevator → nose up (+q), rudder → yaw right."""
    pwm = level_pwm()
    pwm[channel] = 1700
    state = None
    for _ in range(60):
        state = running.fw.exchange(pwm)
    assert state is not None
    assert state["imu"]["gyro"][axis] > 0.02


def test_lock_step_no_packet_no_physics_time(running: Running) -> None:
    last = None
    for _ in range(10):
        last = running.fw.exchange(level_pwm())
    assert last is not None
    t_before = running.session.driver.time_s
    time.sleep(0.5)
    assert running.session.driver.time_s == t_before
    nxt = running.fw.exchange(level_pwm())
    assert nxt is not None
    assert nxt["timestamp"] == pytest.approx(last["timestamp"] + DT, abs=1e-9)
    assert nxt["timestamp"] == pytest.approx(11 * DT, abs=1e-9)


def test_repeated_frame_is_answered_without_a_step(running: Running) -> None:
    for _ in range(5):
        running.fw.exchange(level_pwm())
    addr = running.server.address
    running.fw.sock.sendto(servo_packet(5, level_pwm()), addr)
    first = running.fw.receive()
    pwm = level_pwm()
    pwm[1] = 1900  # a re-sent frame carries the same outputs; even if not, no step
    running.fw.sock.sendto(servo_packet(5, pwm), addr)
    again = running.fw.receive()
    assert first is not None and first == again
    assert running.session.driver.time_s == pytest.approx(6 * DT, abs=1e-12)
    assert running.session.stats()["repeats"] == 1


def test_lower_frame_count_resets_the_physics(running: Running) -> None:
    fresh = running.fw.exchange(level_pwm())
    pwm = level_pwm()
    pwm[1] = 1750
    for _ in range(200):
        moved = running.fw.exchange(pwm)
    assert moved is not None and abs(moved["attitude"][1] - fresh["attitude"][1]) > 0.01
    restarted = running.fw.exchange(level_pwm(), frame_count=0)
    assert restarted == fresh
    assert running.session.stats()["restarts"] == 1
    assert any("restarted" in line for line in running.lines)


def test_frame_count_gaps_are_counted_and_reported(running: Running) -> None:
    for _ in range(3):
        running.fw.exchange(level_pwm())
    state = running.fw.exchange(level_pwm(), frame_count=7)  # frames 3..6 never arrived
    assert state is not None and state["timestamp"] == pytest.approx(4 * DT, abs=1e-9)
    running.fw.exchange(level_pwm(), frame_count=8)
    running.fw.exchange(level_pwm(), frame_count=12)
    stats = running.session.stats()
    assert stats["gaps"] == 2 and stats["missed"] == 4 + 3
    assert any("frames missed" in line for line in running.lines)


def test_departure_is_reported_and_the_run_goes_on(running: Running) -> None:
    pwm = neutral_pwm(throttle=1000)
    pwm[0] = pwm[3] = 1900  # full right aileron and rudder, idle: a spiral dive
    state = None
    for _ in range(400 * 15):
        state = running.fw.exchange(pwm)
        if running.session.stats()["departures"]:
            break
    assert running.session.stats()["departures"] == 1
    assert any("departure 1" in line for line in running.lines)
    after = running.fw.exchange(level_pwm())
    assert state is not None and after is not None
    assert after["timestamp"] == pytest.approx(state["timestamp"] + DT, abs=1e-9)


def test_garbage_is_ignored_and_counted(running: Running) -> None:
    addr = running.server.address
    running.fw.sock.sendto(b"\x00" * 40, addr)  # bad magic
    running.fw.sock.sendto(servo_packet(0, level_pwm())[:-2], addr)  # short
    assert running.fw.receive(timeout_s=0.3) is None
    assert running.session.stats()["bad_packets"] == 2
    assert running.fw.exchange(level_pwm()) is not None


def test_servo_mapping_comes_from_the_defaults_file(tmp_path: Path) -> None:
    parm = tmp_path / "reversed.parm"
    parm.write_text(default_parm_path().read_text() + "\nSERVO2_REVERSED 1\n")
    r = Running(make_session(parm))
    try:
        pwm = level_pwm()
        pwm[1] = 1700
        for _ in range(60):
            state = r.fw.exchange(pwm)
        assert state is not None and state["imu"]["gyro"][1] < -0.02  # reversed: nose down
    finally:
        r.close()


def test_ground_start_waits_for_throttle_then_takes_off() -> None:
    r = Running(make_session(start="ground"))
    try:
        idle = None
        for _ in range(200):
            idle = r.fw.exchange(neutral_pwm(throttle=1000))
        assert idle is not None and idle["velocity"] == [0.0, 0.0, 0.0]
        assert idle["imu"]["accel_body"][2] == pytest.approx(-G * math.cos(0.04064), abs=1e-3)
        for _ in range(400):  # 1 s with the throttle up: the run at 4 m/s²
            run = r.fw.exchange(neutral_pwm(throttle=1600))
        assert run is not None and run["velocity"][0] == pytest.approx(4.0, abs=0.02)
        assert run["imu"]["accel_body"][0] > 3.9
    finally:
        r.close()


def test_shipped_defaults_hold_what_the_firmware_needs() -> None:
    params = parse_parm(default_parm_path().read_text())
    assert params["ARSPD_SKIP_CAL"] == 1 and params["ARSPD_OFFSET"] == params["SIM_ARSPD_OFS"]
    assert params["SCHED_LOOP_RATE"] >= 63
    functions = {int(params[f"SERVO{n}_FUNCTION"]) for n in range(1, 5)}
    assert functions == {4, 19, 70, 21}


def test_cli_prints_the_parameters_and_serves(tmp_path: Path) -> None:
    env = {**os.environ, "MAVLINK20": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "ardupilot-physics",
                             "--port", "0"], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(3)]
        port = int(lines[0].split("udp=127.0.0.1:")[1].split()[0])
        while not (line := proc.stdout.readline()).startswith("start ArduPlane"):
            lines.append(line)
        text = "".join(lines)
        for needed in ("ARSPD_SKIP_CAL 1", "ARSPD_OFFSET 2013", "SCHED_LOOP_RATE 100",
                       "SERVO2_FUNCTION 19"):
            assert needed in text
        assert "--model JSON:127.0.0.1" in line and "--sim-port-out" in line
        fw = FakeArduPilot(("127.0.0.1", port))
        assert fw.exchange(level_pwm()) is not None
        fw.close()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0
        assert '"frames": 1' in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
