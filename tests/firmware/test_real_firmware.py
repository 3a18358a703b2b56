"""The optional real-firmware tier: real ArduPlane / PX4 SITL flying our physics.

Runs only when ``GROUNDTUNE_ARDUPLANE`` names an arduplane SITL binary (built by the user per
ArduPilot's documentation) or ``GROUNDTUNE_PX4`` a PX4 SITL binary or build folder (per PX4's);
otherwise every test here is reported **skipped** with that reason (never as passed). The
project's CI sets neither: this tier has not been run against firmware in this project's CI.

Per autopilot, two tests:

- the link only: HEARTBEAT from the autopilot (MAV_AUTOPILOT_ARDUPILOTMEGA / PX4), parameters
  readable in its encoding, the scenario's mode set (DO_SET_MODE, confirmed by HEARTBEAT) and
  the previous one restored;
- a full ``groundtune tune --connect ... --scenario scenarios/<autopilot>_pitch.toml`` session,
  which must complete converged, and whose final gains' truth (bench/firmware_truth.py over the
  same firmware and physics: calm air, no noise of ours, 6 periods of the scenario's multisine,
  2 dropped, fitted by the estimator-free match) must be within 2 % of every target.

    GROUNDTUNE_ARDUPLANE=/path/to/arduplane python -m pytest -m real_firmware
    GROUNDTUNE_PX4=/path/to/PX4-Autopilot/build/px4_sitl_default python -m pytest -m real_firmware
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from firmware_launch import (
    ARDUPLANE_ENV,
    PX4_ENV,
    PX4_GCS_REMOTE,
    PX4_SIM_BASE,
    ROOT,
    SKIP_ARDUPLANE,
    SKIP_PX4,
    FirmwareRun,
    ThrottleHolder,
    arduplane_command,
    arduplane_defaults,
    arduplane_ports,
    physics_command,
    pick_instance,
    px4_command,
    px4_ports,
    udp_port_free,
)

from bench.firmware_truth import measure_over_link, open_link
from groundtune.protocol.flight_modes import flight_mode, mode_name
from groundtune.session.scenario import Scenario, load_scenario

pytestmark = [pytest.mark.real_firmware, pytest.mark.slow]
needs_arduplane = pytest.mark.skipif(not os.environ.get(ARDUPLANE_ENV), reason=SKIP_ARDUPLANE)
needs_px4 = pytest.mark.skipif(not os.environ.get(PX4_ENV), reason=SKIP_PX4)
SPEEDUP = float(os.environ.get("GROUNDTUNE_FIRMWARE_SPEEDUP", "5"))
SESSION_TIMEOUT_S = 3 * 3600.0
MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4 = 3, 12


def _scenario(name: str) -> tuple[Path, Scenario]:
    path = ROOT / "scenarios" / f"{name}.toml"
    return path, load_scenario(path)


def _wait_link(url: str, scenario: Scenario, run: FirmwareRun, timeout_s: float = 120.0) -> None:
    """Retry until the firmware answers on ``url`` (it boots, then serves MAVLink)."""
    end, last = time.monotonic() + timeout_s, ""
    while time.monotonic() < end:
        try:
            open_link(url, scenario, lambda _s: None, timeout_s=10.0).conn.close()
            return
        except Exception as err:  # not up yet
            last = f"{type(err).__name__}: {err}"
            time.sleep(2.0)
    raise AssertionError(f"no MAVLink on {url} in {timeout_s:g} s ({last}); logs:\n"
                         + "\n".join(run.log_text(n)[-3000:] for n in ("physics", "firmware")))


@pytest.fixture
def arduplane(tmp_path: Path) -> Iterator[tuple[str, Scenario, Path, FirmwareRun]]:
    """ArduPlane SITL on our JSON physics; yields (MAVLink URL, scenario, its path, the run)."""
    binary = Path(os.environ[ARDUPLANE_ENV])
    path, sc = _scenario("arduplane_pitch")
    with FirmwareRun(tmp_path) as run:
        run.start("physics", physics_command("ardupilot", path, 0))
        port = run.wait_listening("physics")
        instance = pick_instance(arduplane_ports)
        run.start("firmware", arduplane_command(
            binary, instance=instance, physics_port=port, defaults=arduplane_defaults(binary),
            home_alt_m=float(sc.flight["altitude_m"]), speedup=SPEEDUP))
        ports = arduplane_ports(instance)
        url = f"tcp:127.0.0.1:{ports[0][1]}"
        _wait_link(url, sc, run)
        pwm = _arduplane_arm_in_fbwa(url, sc)
        with ThrottleHolder(f"tcp:127.0.0.1:{ports[1][1]}", pwm):
            yield url, sc, path, run


def _arduplane_arm_in_fbwa(url: str, sc: Scenario) -> int:
    """FBWA (holds the attitude while the session starts), armed (else the throttle stays at
    its minimum and the airplane glides off the condition); the cruise throttle's RC3 PWM."""
    s = open_link(url, sc, lambda _s: None, timeout_s=10.0)
    try:
        s.link.set_mode(flight_mode("ardupilot", "FBWA"))
        lo, hi = s.params.read("RC3_MIN"), s.params.read("RC3_MAX")
        pwm = int(round(lo + s.params.read("TRIM_THROTTLE") / 100.0 * (hi - lo)))
        c = s.conn
        c.mav.command_long_send(c.target_system, c.target_component, 400, 0,
                                1, 2989, 0, 0, 0, 0, 0)  # arm (forced: in the air)
        c.pump(2.0)
        return pwm
    finally:
        s.conn.close()


@pytest.fixture
def px4(tmp_path: Path) -> Iterator[tuple[str, Scenario, Path, FirmwareRun]]:
    """PX4 SITL on our HIL simulator, armed at rest and flown off the takeoff run."""
    if not udp_port_free(PX4_GCS_REMOTE):
        pytest.fail(f"UDP {PX4_GCS_REMOTE} (where PX4 sends its GCS stream) is in use")
    path, sc = _scenario("px4_pitch")
    instance = pick_instance(px4_ports)
    argv, env = px4_command(Path(os.environ[PX4_ENV]), instance=instance)
    with FirmwareRun(tmp_path) as run:
        run.start("physics", physics_command("px4", path, PX4_SIM_BASE + instance))
        run.wait_listening("physics")
        (tmp_path / "rootfs").mkdir()
        run.start("firmware", argv, env=env, cwd=tmp_path / "rootfs")
        url = f"udpin:127.0.0.1:{PX4_GCS_REMOTE}"
        _wait_link(url, sc, run)
        _px4_take_off(url, sc)
        yield url, sc, path, run


def _px4_take_off(url: str, sc: Scenario, timeout_s: float = 120.0) -> None:
    """Arm at rest in STABILIZED with the stick centred and cruise throttle: the HIL server
    runs its takeoff run and releases the airplane trimmed at the test condition."""
    s = open_link(url, sc, lambda _s: None, timeout_s=10.0)
    try:
        # no manual-control-loss failsafe between maneuvers (the session streams MANUAL_CONTROL
        # only while it excites)
        s.params.write("NAV_RCL_ACT", 0.0)
        s.link.set_mode(flight_mode("px4", "STABILIZED"))
        c = s.conn
        c.mav.command_long_send(c.target_system, c.target_component, 400, 0,
                                1, 0, 0, 0, 0, 0, 0)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            c.mav.manual_control_send(c.target_system, 0, 0, 600, 0, 0)
            c.pump(0.05)
            speed = s.tel.series("airspeed_m_s").values
            if speed.size and speed[-1] > 0.9 * float(sc.flight["airspeed_m_s"]):
                return
        raise AssertionError("PX4 did not reach the test airspeed after arming")
    finally:
        s.conn.close()


def _link_check(url: str, sc: Scenario, autopilot_id: int, names: tuple[str, ...]) -> None:
    s = open_link(url, sc, lambda _s: None, timeout_s=10.0)
    try:
        assert s.conn.vehicle is not None and s.conn.vehicle.autopilot == autopilot_id
        for name in names:
            assert isinstance(s.params.read(name), float)
        s.link.prepare()  # reads the stick parameters, sets and confirms the scenario's mode
        assert s.link.mode is not None
        assert mode_name(s.link.autopilot, s.link.custom_mode or 0) == s.link.mode.name
        before = s.link.initial_mode
        s.link.restore()
        assert s.link.custom_mode == before, (s.link.custom_mode, before)
    finally:
        s.conn.close()


def _session_and_truth(url: str, sc: Scenario, path: Path, out: Path) -> None:
    cmd = [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario", str(path),
           "--out", str(out), "--no-rrd", "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=SESSION_TIMEOUT_S,
                          cwd=ROOT, check=False)
    assert done.returncode == 0, done.stderr[-4000:]
    summary = json.loads(done.stdout)
    assert summary["state"] == "done" and summary["converged"], summary["reason"]
    truth = measure_over_link(url, sc, summary["gains"], periods=6, discard=2,
                              say=lambda _s: None)
    errors = truth.relative_error({m.name: m.target for m in sc.metrics})
    assert all(abs(e) <= 0.02 for e in errors.values()), (errors, truth)


@needs_arduplane
def test_arduplane_link(arduplane: tuple[str, Scenario, Path, FirmwareRun]) -> None:
    url, sc, _path, _run = arduplane
    _link_check(url, sc, MAV_AUTOPILOT_ARDUPILOTMEGA,
                ("PTCH_RATE_P", "PTCH2SRV_TCONST", "RC2_TRIM", "SCHED_LOOP_RATE"))


@needs_arduplane
def test_arduplane_session_truth_within_2_percent(
        arduplane: tuple[str, Scenario, Path, FirmwareRun], tmp_path: Path) -> None:
    url, sc, path, _run = arduplane
    _session_and_truth(url, sc, path, tmp_path / "run")


@needs_px4
def test_px4_link(px4: tuple[str, Scenario, Path, FirmwareRun]) -> None:
    url, sc, _path, _run = px4
    _link_check(url, sc, MAV_AUTOPILOT_PX4, ("FW_PR_P", "FW_P_TC", "FW_MAN_P_MAX"))


@needs_px4
def test_px4_session_truth_within_2_percent(
        px4: tuple[str, Scenario, Path, FirmwareRun], tmp_path: Path) -> None:
    url, sc, path, _run = px4
    _session_and_truth(url, sc, path, tmp_path / "run")
