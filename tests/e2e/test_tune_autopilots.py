"""Real-autopilot sessions over MAVLink: ArduPlane-style and PX4-style surrogates.

The vehicle is a SITL server in this process serving the scenario's autopilot personality (so the
test reads its true mode, arming state, parameters and RC override counters); the ground station
is a separate ``groundtune tune --connect`` process. The vehicle starts in its scenario's
starting mode (ArduPlane ACRO, PX4 MANUAL) with
pre-session gains that differ from the scenario's start values, so a restore is told apart from
leaving the session's values. Every test checks that the tool never armed or disarmed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario, scenario_from_dict
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation
from sitl_bridge.server.cli import warm_up

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

ARDU = SCENARIO_DIR / "arduplane_pitch.toml"
PX4 = SCENARIO_DIR / "px4_pitch.toml"
PRE = {ARDU: {"PTCH_RATE_P": 0.17, "PTCH2SRV_TCONST": 0.55},
       PX4: {"FW_PR_P": 0.1, "FW_P_TC": 0.45}}


class Vehicle:
    """An autopilot-personality SITL server with pre-session gains, telemetry to ``target``."""

    def __init__(self, scenario: Path, target: tuple[str, int], tmp: Path,
                 armed: bool = True) -> None:
        params = tmp / "vehicle.params"
        params.write_text("".join(f"{k},{v}\n" for k, v in PRE[scenario].items()))
        sim = make_simulation(sim_config(load_scenario(scenario)), seed=3)
        warm_up(sim)  # first calls (compiled airframe, first excitation) before the clock runs
        self.server = SitlServer(ServerConfig(udp_target=target, speedup=3.0, seed=3,
                                              params_file=params), sim=sim)
        self.server.sim.autopilot.armed = armed
        self.server.start()

    @property
    def mode(self) -> str:
        return str(self.server.sim.autopilot.mode)

    @property
    def armed(self) -> bool:
        return bool(self.server.sim.autopilot.armed)

    def gains(self, names: Iterator[str] | tuple[str, ...]) -> dict[str, float]:
        return {n: float(self.server.params.get(n)) for n in names}

    def close(self) -> None:
        self.server.stop()
        self.server.close()


def _vehicle(scenario: Path, tmp: Path, armed: bool = True) -> tuple[Vehicle, str]:
    port = free_udp_port()
    return Vehicle(scenario, ("127.0.0.1", port), tmp, armed), f"udpin:127.0.0.1:{port}"


def _tune(url: str, out: Path, scenario: Path) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario",
           str(scenario), "--out", str(out), "--no-rrd"]
    env = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)


def _wait_for(pred: Callable[[], bool], timeout_s: float,
              proc: subprocess.Popen[bytes] | None = None) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.05)
    text = ""
    if proc is not None:
        if proc.poll() is None:
            proc.kill()
        text = proc.communicate(timeout=30)[0].decode(errors="replace")
    raise AssertionError(f"condition not reached in time; ground station said:\n{text}")


def _identified(journal: Path) -> int:
    if not journal.exists():
        return 0
    return journal.read_text().count('"__type__": "EstimateReady"')


def _tlog(path: Path) -> list[tuple[str, int, object]]:
    """(type, source system, message) of every message in a tlog."""
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_match()) is not None:
        out.append((msg.get_type(), msg.get_srcSystem(), msg))
    return out


def _no_arming_commands(messages: list[tuple[str, int, object]]) -> None:
    cmds = [int(m.command) for t, _, m in messages if t == "COMMAND_LONG"]  # type: ignore[attr-defined]
    assert 400 not in cmds, "the ground station sent MAV_CMD_COMPONENT_ARM_DISARM"
    assert 176 in cmds  # DO_SET_MODE was used for the mode


def test_arduplane_ctrl_c_restores_mode_and_gains_override_in_rc_channels(
        tmp_path: Path) -> None:
    v, url = _vehicle(ARDU, tmp_path)
    names = tuple(PRE[ARDU])
    try:
        assert v.mode == "ACRO"  # the scenario's [sitl] starting mode
        out = tmp_path / "run"
        proc = _tune(url, out, ARDU)
        _wait_for(lambda: _identified(out / "journal.jsonl") >= 2, 300.0, proc)
        assert v.mode == "FBWA"  # set and flown
        assert v.gains(names) != pytest.approx(PRE[ARDU])  # the session's gains are on it
        assert v.server.counters()["rc_override"] > 200
        assert v.server.counters()["rc_override_refused"] == 0
        proc.send_signal(signal.SIGINT)
        text = proc.communicate(timeout=90)[0].decode()
        assert proc.returncode == 1, text
        assert v.mode == "ACRO", text
        assert v.gains(names) == pytest.approx(PRE[ARDU], abs=1e-6)
        assert v.armed
        assert v.server.sim.autopilot is not None
        assert "restored and confirmed: yes" in text and "mode ACRO confirmed" in text
        assert read_journal(out / "journal.jsonl").entries[-1].state == "aborted"
        messages = _tlog(out / "flight.tlog")
        _no_arming_commands(messages)
        overrides = [m for t, s, m in messages if t == "RC_CHANNELS_OVERRIDE"]
        assert overrides and {s for t, s, _ in messages if t == "RC_CHANNELS_OVERRIDE"} == {255}
        assert any(int(m.chan2_raw) == 0 for m in overrides)  # type: ignore[attr-defined]
        chan2 = np.array([int(m.chan2_raw) for t, s, m in messages  # type: ignore[attr-defined]
                          if t == "RC_CHANNELS" and s == 1])
        assert np.ptp(chan2) > 60  # the excitation is in the vehicle's own RC_CHANNELS
        assert v.server.sim.autopilot.armed  # never disarmed
    finally:
        v.close()


def test_px4_abort_on_flight_condition_restores_mode_and_bytewise_gains(
        tmp_path: Path) -> None:
    """The scenario asks for 30 m/s (+-1): the condition is not held, the session aborts."""
    raw = tomllib.loads(PX4.read_text())
    raw["flight"].update(airspeed_m_s=30.0, airspeed_tol_m_s=1.0, condition_wait_s=3.0)
    scenario_from_dict(raw)  # valid (the vehicle itself flies the original 24.4 m/s)
    path = tmp_path / "px4_fast.toml"
    path.write_text(_toml(raw))
    v, url = _vehicle(PX4, tmp_path)
    names = tuple(PRE[PX4])
    try:
        out = tmp_path / "run"
        proc = _tune(url, out, path)
        text = proc.communicate(timeout=180)[0].decode()
        assert "flight condition not held" in text and "airspeed" in text, text
        assert v.mode == "MANUAL", text
        assert v.gains(names) == pytest.approx(PRE[PX4], abs=1e-6)
        assert "restored and confirmed: yes" in text
        messages = _tlog(out / "flight.tlog")
        _no_arming_commands(messages)
        sets = [m for t, _, m in messages if t == "PARAM_SET"]
        assert {int(m.param_type) for m in sets} == {9}  # type: ignore[attr-defined]
        assert v.armed
    finally:
        v.close()


def test_require_armed_refuses_a_disarmed_vehicle_and_touches_nothing(tmp_path: Path) -> None:
    raw = tomllib.loads(ARDU.read_text())
    raw["vehicle"]["arming"] = "require_armed"
    path = tmp_path / "ardu_armed.toml"
    path.write_text(_toml(raw))
    v, url = _vehicle(ARDU, tmp_path, armed=False)
    try:
        proc = _tune(url, tmp_path / "run", path)
        text = proc.communicate(timeout=90)[0].decode()
        assert proc.returncode != 0 and "disarmed" in text, text
        assert not v.armed and v.mode == "ACRO"
        assert v.gains(tuple(PRE[ARDU])) == pytest.approx(PRE[ARDU], abs=1e-6)
        cmds = [int(m.command) for t, _, m in _tlog(tmp_path / "run" / "flight.tlog")
                if t == "COMMAND_LONG"]  # type: ignore[attr-defined]
        assert 400 not in cmds and 176 not in cmds
    finally:
        v.close()


def _toml(d: dict[str, object], prefix: str = "") -> str:
    """A minimal TOML writer for scenario dictionaries (tables of scalars and lists)."""
    scalars, tables = [], []
    for k, val in d.items():
        if isinstance(val, dict):
            tables.append((k, val))
        else:
            scalars.append(f"{k} = {_value(val)}")
    out = ([f"[{prefix}]"] if prefix and scalars else []) + scalars
    for k, val in tables:
        out.append(_toml(val, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out) + "\n"


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)
