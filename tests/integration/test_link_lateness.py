"""Late samples measured live: a SITL's telemetry through a relay limited like a radio arrives
as late as the radio's queue holds (2048 B at 6000 B/s: 0.34 s); through an unlimited relay
it is on time. The lateness is measured by :class:`groundtune.session.link_health.LinkMonitor`
against the vehicle's SYSTEM_TIME (the SITL's boot wall time, re-anchored with its clock)."""

from __future__ import annotations

import pytest

from groundtune.evaluation.sim_setup import sim_config
from groundtune.link.connection import Connection
from groundtune.link.profiles import load_profile
from groundtune.session.link_health import LinkMonitor
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = [pytest.mark.integration]

SPEEDUP = 1.5


def _late_s(bandwidth_b_s: float) -> list[float]:
    radio = Faults(bandwidth_bytes_s=bandwidth_b_s)
    relay = FaultRelay(("127.0.0.1", 9), to_target=radio, from_target=radio)
    sim = make_simulation(sim_config(load_scenario(SCENARIO_DIR / "paper_fr_pair.toml")), seed=1)
    server = SitlServer(ServerConfig(udp_target=relay.address, speedup=SPEEDUP, seed=1), sim=sim)
    server.start()
    relay.target = server.udp_address  # type: ignore[assignment]
    relay.start()
    try:
        with Connection(f"udpout:{relay.address[0]}:{relay.address[1]}") as conn:
            conn.wait_vehicle(timeout_s=30.0)
            conn.request_streams(dict(load_profile("sitl").streams_hz))
            conn.pump(2.0)
            mon = LinkMonitor(lambda _s: None, None, window_packets=200, grace_s=0.0,
                              clock_rate=SPEEDUP)
            conn.add_listener(mon.feed)
            conn.pump(6.0)
        return mon.late_s
    finally:
        relay.stop()
        server.stop()
        server.close()


def test_a_radio_queue_makes_the_samples_late_and_an_open_link_does_not() -> None:
    radio = _late_s(6000.0)
    assert radio and 0.25 < sorted(radio)[len(radio) // 2] < 0.6, radio
    open_link = _late_s(0.0)
    assert open_link and sorted(open_link)[len(open_link) // 2] < 0.15, open_link
