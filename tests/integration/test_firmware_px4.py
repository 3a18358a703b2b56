"""The PX4 HIL server over real loopback TCP, driven by a fake PX4 (simulator_mavlink side).

The fake (tests/integration/fake_px4.py) parses and packs with pymavlink, independently of the
server's own MAVLink framing; the server is the real one (listener, session, nonlinear
airframe) in a thread on an ephemeral port.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fake_px4 import FakePx4, controls

from sitl_bridge.config import SimConfig
from sitl_bridge.firmware.airframe_driver import (
    PX4_MIN_NOISE,
    AirframeDriver,
    DriverOptions,
    project_noise,
)
from sitl_bridge.firmware.ardupilot_json import FirmwareProtocolError
from sitl_bridge.firmware.px4_hil import DEFAULT_HOME, Px4HilSession
from sitl_bridge.firmware.px4_server import Px4HilServer, session_factory
from sitl_bridge.model.atmosphere import isa

pytestmark = pytest.mark.integration

G = 9.80665
STEP_US = 4000
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TRIM_THROTTLE = 0.31546  # the model's trim at 24.384 m/s, 304.8 m


class Running:
    """A HIL server thread with sessions of the given start mode and noise scale."""

    def __init__(self, start: str = "air", noise_scale: float = 1.0,
                 boot_speedup: float = 0.02) -> None:
        noise = project_noise(noise_scale).floor(PX4_MIN_NOISE)
        self.driver = AirframeDriver(SimConfig(noise_scale=noise_scale),
                                     DriverOptions(step_s=STEP_US / 1e6, start=start,  # type: ignore[arg-type]
                                                   noise=noise, seed=3))

        def make() -> Px4HilSession:
            self.driver.reset()
            return Px4HilSession(self.driver)
        self.lines: list[str] = []
        self.server = Px4HilServer(make, port=0, boot_speedup=boot_speedup,
                                   log=self.lines.append)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, args=(self.stop,), daemon=True)
        self.thread.start()

    def connect(self) -> FakePx4:
        return FakePx4(self.server.address)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        self.server.close()


@pytest.fixture
def air() -> Iterator[Running]:
    r = Running("air")
    yield r
    r.close()


@pytest.fixture
def ground() -> Iterator[Running]:
    r = Running("ground")
    yield r
    r.close()


def sensors(px4: FakePx4, n: int, ctrl: list[float], armed: bool = False) -> list[Any]:
    out = []
    for _ in range(n):
        s = px4.next_message("HIL_SENSOR")
        assert s is not None
        out.append(s)
        px4.answer(s, ctrl, armed)
    return out


def longest_run(values: list[float]) -> int:
    """Longest stretch of consecutive identical values."""
    best = run = 1
    for a, b in zip(values, values[1:], strict=False):
        run = run + 1 if a == b else 1
        best = max(best, run)
    return best


def test_lock_step_on_time_usec(air: Running) -> None:
    px4 = air.connect()
    try:
        got = sensors(px4, 300, controls())
        times = [s.time_usec for s in got]
        assert times == list(range(STEP_US, STEP_US * 301, STEP_US))  # one step per answer
        pending = px4.next_message("HIL_SENSOR", timeout_s=2.0)  # the 301st, unanswered
        assert pending is not None and pending.time_usec == 301 * STEP_US
        t_phys = air.driver.time_s
        assert t_phys == pytest.approx(300 * STEP_US / 1e6, abs=1e-9)
        time.sleep(0.4)  # no answer: no physics time, no new sensor
        assert px4.next_message("HIL_SENSOR", timeout_s=0.2) is None
        assert air.driver.time_s == t_phys
        px4.answer(pending, controls(), time_usec=pending.time_usec - STEP_US)  # stale
        assert px4.next_message("HIL_SENSOR", timeout_s=0.3) is None
        assert air.server.session is not None and air.server.session.stale == 1
        px4.answer(pending, controls())
        nxt = px4.next_message("HIL_SENSOR", timeout_s=2.0)
        assert nxt is not None and nxt.time_usec == pending.time_usec + STEP_US
    finally:
        px4.close()


def test_server_steps_on_its_own_until_the_first_answer() -> None:
    r = Running("ground", boot_speedup=1.0)  # PX4 boots on the first ~20 sensor samples
    px4 = r.connect()
    try:
        first = [px4.next_message("HIL_SENSOR", timeout_s=2.0) for _ in range(10)]
        assert all(s is not None for s in first)
        assert [s.time_usec for s in first] == list(range(STEP_US, STEP_US * 11, STEP_US))
        sensors(px4, 3, controls())  # answers: lock-step from here on
        assert r.server.session is not None and r.server.session.first_answer
    finally:
        px4.close()
        r.close()


def test_message_set_and_units_in_flight(air: Running) -> None:
    px4 = air.connect()
    try:
        hb = px4.next_message(timeout_s=2.0)
        assert hb is not None and hb.get_type() == "HEARTBEAT"
        got = sensors(px4, 250, controls(throttle=TRIM_THROTTLE), armed=True)
        names = [m.get_type() for m in px4.received]
        assert names.count("HIL_GPS") == 10  # 10 Hz of physics time over 1 s (250 steps)
        s = got[0]
        assert s.fields_updated == 0x1FFF and s.id == 0
        theta = math.radians(2.3286)
        mean = {f: sum(getattr(m, f) for m in got[:25]) / 25 for f in
                ("xacc", "yacc", "zacc", "abs_pressure", "diff_pressure", "temperature")}
        assert mean["xacc"] == pytest.approx(G * math.sin(theta), abs=0.15)
        assert mean["zacc"] == pytest.approx(-G * math.cos(theta), abs=0.15)
        atm = isa(304.8)
        assert mean["abs_pressure"] == pytest.approx(atm.pressure_pa / 100.0, abs=0.05)  # hPa
        q_hpa = 0.5 * atm.density_kg_m3 * 24.384**2 / 100.0
        assert mean["diff_pressure"] == pytest.approx(q_hpa, abs=0.05)
        assert mean["temperature"] == pytest.approx(atm.temperature_k - 273.15, abs=0.05)
        assert s.pressure_alt == pytest.approx(304.8, abs=2.0)
        assert math.sqrt(s.xmag**2 + s.ymag**2 + s.zmag**2) == pytest.approx(0.48, abs=0.02)
        gps = [m for m in px4.received if m.get_type() == "HIL_GPS"]
        g0, g1 = gps[0], gps[-1]
        assert g0.fix_type == 3 and g0.satellites_visible >= 6
        assert g0.lat == pytest.approx(DEFAULT_HOME[0] * 1e7, abs=20)
        assert g0.lon == pytest.approx(DEFAULT_HOME[1] * 1e7, abs=20)
        assert g0.alt == pytest.approx(304800, abs=200)  # mm
        assert g1.vn == pytest.approx(2438, abs=15) and abs(g1.ve) < 15  # cm/s
        assert g1.vel == pytest.approx(2438, abs=15) and g1.cog in (0, 35999, 1, 35998)
        dlat_m = (g1.lat - g0.lat) * 1e-7 * math.pi / 180 * 6378137.0
        assert dlat_m == pytest.approx(24.384 * 0.9, abs=0.5)  # 0.9 s between first and last
    finally:
        px4.close()


def test_sensor_noise_is_always_present() -> None:
    r = Running("ground", noise_scale=0.0)  # noise-free scenario: PX4's floor stays on
    px4 = r.connect()
    try:
        got = sensors(px4, 100, controls())
        for field in ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag",
                      "abs_pressure", "diff_pressure", "temperature"):
            values = [getattr(s, field) for s in got]
            assert longest_run(values) <= 2, field  # PX4: stale after 100 identical values
            assert len(set(values)) > 50, field
    finally:
        px4.close()
        r.close()
    with pytest.raises(FirmwareProtocolError, match="noise"):
        Px4HilSession(AirframeDriver(SimConfig(), DriverOptions(step_s=0.004)))


@pytest.mark.parametrize(("kwargs", "field"), [({"elevator": 0.4}, "ygyro"),
                                               ({"aileron": 0.4}, "xgyro"),
                                               ({"rudder": 0.4}, "zgyro")])
def test_actuator_mapping_signs(air: Running, kwargs: dict[str, float], field: str) -> None:
    """PX4 airframe 1030: +elevator nose up, +aileron (right up/left down) roll right, +rudder
    yaw right — each shows as a positive body rate."""
    px4 = air.connect()
    try:
        got = sensors(px4, 60, controls(**kwargs), armed=True)
        assert sum(getattr(s, field) for s in got[-10:]) / 10 > 0.03
    finally:
        px4.close()


def test_throttle_and_arming_drive_the_takeoff_run(ground: Running) -> None:
    px4 = ground.connect()
    try:
        sensors(px4, 250, controls(throttle=0.0))  # disarmed: at rest
        gps = [m for m in px4.received if m.get_type() == "HIL_GPS"]
        assert gps[-1].vel < 10 and gps[-1].cog == 65535  # cm/s of GNSS noise only
        sensors(px4, 250, controls(throttle=0.6), armed=True)  # armed: 1 s of the run
        gps = [m for m in px4.received if m.get_type() == "HIL_GPS"]
        assert gps[-1].vn == pytest.approx(400 * 0.9, abs=30)
        assert ground.server.session is not None
        assert ground.server.session.last_command is not None
        assert ground.server.session.last_command.throttle == pytest.approx(0.6)
        assert ground.driver.phase == "takeoff"
    finally:
        px4.close()


def test_reconnect_starts_a_fresh_run(air: Running) -> None:
    px4 = air.connect()
    sensors(px4, 50, controls(elevator=0.3))
    px4.close()
    px4 = air.connect()
    try:
        first = px4.next_message("HIL_SENSOR", timeout_s=3.0)
        assert first is not None and first.time_usec == STEP_US
        sensors(px4, 10, controls())
        deadline = time.monotonic() + 2.0
        while air.server.connections < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert air.server.connections == 2
        assert air.server.finished and air.server.finished[0]["steps"] >= 50
    finally:
        px4.close()


def test_session_factory_keeps_noise_floor_for_noise_free_scenarios(tmp_path: Path) -> None:
    text = (SCENARIOS / "paper_baseline.toml").read_text()
    assert "noise_scale = 1.0" in text
    scenario = tmp_path / "quiet.toml"
    scenario.write_text(text.replace("noise_scale = 1.0", "noise_scale = 0.0"))
    args = argparse.Namespace(scenario=str(scenario), airspeed=None, altitude=None,
                              turbulence=None, rate=250.0, start="ground", heading=0.0, seed=0,
                              no_mechanical_trim=False, home=DEFAULT_HOME, gps_rate=10.0)
    session = session_factory(args)()
    assert session.driver.config.noise_scale == 0.0
    assert session.driver.options.noise == PX4_MIN_NOISE


def test_cli_listens_and_serves() -> None:
    env = {**os.environ, "MAVLINK20": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "px4-hil", "--port", "0"],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        port = int(line.split("tcp=127.0.0.1:")[1].split()[0])
        px4 = FakePx4(("127.0.0.1", port))
        got = sensors(px4, 5, controls())
        assert got[0].time_usec == STEP_US
        px4.close()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0 and '"px4_hil"' in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_lean_fake_px4_of_the_benchmark_is_in_lock_step(air: Running) -> None:
    """The benchmark's cheaper client: its own framing must keep the same lock-step."""
    from fake_px4 import LeanFakePx4

    px4 = LeanFakePx4(air.server.address)
    try:
        last = px4.fly(200, controls(throttle=TRIM_THROTTLE), armed=True)
        assert last == 200 * STEP_US
        assert px4.next_sensor_time() == 201 * STEP_US
        assert air.server.session is not None and air.server.session.stale == 0
        assert air.server.session.last_command is not None
        assert air.server.session.last_command.throttle == pytest.approx(TRIM_THROTTLE)
    finally:
        px4.close()
