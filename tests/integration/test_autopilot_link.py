"""The ground station's autopilot pieces against the surrogate's dialects over real loopback.

- PX4's bytewise parameter encoding (groundtune.link.params_io) proven against the PX4-style
  surrogate: INT32 parameters written and read back bytewise; the C-cast encoding of the same
  write is dropped by PX4 without any reply (so the encoding is what makes it work).
- Mode set with DO_SET_MODE and confirmed by HEARTBEAT (session.autopilot_link), restored; an
  unknown-to-the-vehicle mode fails with the reason, not silently.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from groundtune.errors import LinkError, ParamTimeout
from groundtune.evaluation.sim_setup import sim_config
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.protocol.flight_modes import flight_mode
from groundtune.session.autopilot_link import AutopilotLink
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = [pytest.mark.integration]


def _serve(scenario: str) -> Iterator[tuple[SitlServer, Connection]]:
    port = free_udp_port()
    sim = make_simulation(sim_config(load_scenario(SCENARIO_DIR / scenario)), seed=2)
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=2.0, seed=2),
                        sim=sim)
    server.start()
    conn = Connection(f"udpin:127.0.0.1:{port}")
    try:
        conn.wait_vehicle(timeout_s=10.0)
        yield server, conn
    finally:
        conn.close()
        server.stop()
        server.close()


@pytest.fixture
def px4() -> Iterator[tuple[SitlServer, Connection]]:
    yield from _serve("px4_pitch.toml")


@pytest.fixture
def ardu() -> Iterator[tuple[SitlServer, Connection]]:
    yield from _serve("arduplane_pitch.toml")


def test_px4_bytewise_int32_and_real32_round_trip(px4: tuple[SitlServer, Connection]) -> None:
    server, conn = px4
    io = ParamIO(conn, "bytewise")
    assert io.read("FW_ARSP_SCALE_EN") == 1.0  # INT32 1 decoded from its bytes
    assert io.read("PWM_MAIN_MAX2") == 2000.0
    assert io.write("FW_ARSP_SCALE_EN", 0.0) == 0.0
    assert server.params.get("FW_ARSP_SCALE_EN") == 0.0
    assert io.write("PWM_MAIN_MAX2", 1950.0) == 1950.0
    assert server.params.get("PWM_MAIN_MAX2") == 1950.0
    assert io.write("FW_PR_P", 0.123) == pytest.approx(0.123, rel=1e-6)
    assert server.params.get("FW_PR_P") == pytest.approx(0.123, rel=1e-6)


def test_px4_drops_a_c_cast_int32_write_without_reply(px4: tuple[SitlServer, Connection]) -> None:
    server, conn = px4
    io = ParamIO(conn, "c_cast", timeout_s=0.3, tries=2)
    with pytest.raises(ParamTimeout):
        io.write("PWM_MAIN_MAX2", 1950.0)
    assert server.params.get("PWM_MAIN_MAX2") == 2000.0  # unchanged: the encoding matters


def _link(server: SitlServer, conn: Connection, scenario: str, profile: str) -> AutopilotLink:
    prof = load_profile(profile)
    params = ParamIO(conn, prof.param_encoding)
    tel = Telemetry(prof, params.read_calibration(prof.calibration_params()), system_id=1)
    conn.add_listener(tel.feed)
    conn.request_streams(prof.streams_hz)
    return AutopilotLink(conn, params, tel, load_scenario(SCENARIO_DIR / scenario),
                         say=lambda _s: None)


@pytest.mark.parametrize("which", ["ardu", "px4"])
def test_mode_set_confirmed_and_restored(which: str, request: pytest.FixtureRequest) -> None:
    server, conn = request.getfixturevalue(which)
    scenario, profile, target = {"ardu": ("arduplane_pitch.toml", "ardupilot_plane", "FBWA"),
                                 "px4": ("px4_pitch.toml", "px4_fixedwing", "STABILIZED")}[which]
    link = _link(server, conn, scenario, profile)
    armed, before = server.sim.autopilot.armed, server.sim.autopilot.mode
    assert before != target  # the scenario's [sitl] starting mode (ACRO / MANUAL)
    link.prepare()
    assert server.sim.autopilot.mode == target
    assert link.mode is not None and link.mode.matches(link.custom_mode or -1)
    link.restore()
    assert server.sim.autopilot.mode == before
    assert server.sim.autopilot.armed == armed  # arming never touched


def test_mode_the_vehicle_refuses_fails_with_the_reason(
        ardu: tuple[SitlServer, Connection]) -> None:
    server, conn = ardu
    link = _link(server, conn, "arduplane_pitch.toml", "ardupilot_plane")
    link.prepare()
    with pytest.raises(LinkError, match="LOITER"):
        link.set_mode(flight_mode("ardupilot", "LOITER"), timeout_s=2.0)
    assert server.sim.autopilot.mode == "FBWA"  # unchanged


