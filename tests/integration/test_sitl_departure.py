"""A departed airframe does not kill the SITL endpoint: it is held and said once."""

from __future__ import annotations

import math
import time

import pytest

from sitl_bridge.config import SimConfig
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = pytest.mark.integration


def test_departure_holds_the_vehicle_and_the_clock_goes_on() -> None:
    sim = make_simulation(SimConfig(k_q=0.3), seed=1)  # k_q = 0.3 tumbles the airframe
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", 9), speedup=math.inf, seed=1),
                        sim=sim)
    server.start()
    try:
        sim.set_pilot_stick(0.035)
        end = time.monotonic() + 10.0
        while server.departed is None and time.monotonic() < end:
            time.sleep(0.05)
        assert server.departed is not None and "departed" in server.departed
        t_held = server.vehicle_time_s
        time.sleep(0.3)
        assert server.vehicle_time_s > t_held  # heartbeats and parameters still served
        assert server._thread is not None and server._thread.is_alive()
    finally:
        server.stop()
        server.close()
