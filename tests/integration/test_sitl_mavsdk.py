"""A client nobody here wrote: MAVSDK (mavsdk 4.x, libcmavsdk via ctypes) against the SITL."""

from __future__ import annotations

import os
import socket
import time
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

from sitl_bridge.server.server import ServerConfig, SitlServer  # noqa: E402

pytestmark = pytest.mark.integration


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_mavsdk_connects_reads_attitude_and_reads_writes_a_sas_gain() -> None:
    port = free_udp_port()
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=1.0, seed=5))
    server.start()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None and system.get_system_id() == 1
        telemetry = Telemetry(system)
        angles: list[Any] = []
        handle = telemetry.subscribe_attitude_euler(lambda data, _: angles.append(data))
        deadline = time.monotonic() + 5.0
        while len(angles) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        telemetry.unsubscribe_attitude_euler(handle)
        assert len(angles) >= 20
        trim_deg = server.sim.trim.alpha_rad * 57.29577951308232  # level flight: pitch = alpha
        pitch = sum(a.pitch_deg for a in angles) / len(angles)
        assert abs(pitch - trim_deg) < 0.5
        param = Param(system)
        assert param.get_param_float("SAS_KQ") == 0.0
        param.set_param_float("SAS_KQ", -0.125)
        assert server.params.get("SAS_KQ") == -0.125 and server.sim.gains[1] == -0.125
        assert param.get_param_float("SAS_KQ") == -0.125
        with pytest.raises(Exception, match="VALUE_OUT_OF_RANGE"):
            param.set_param_float("SAS_KQ", 99.0)
        assert server.params.get("SAS_KQ") == -0.125
    finally:
        sdk.destroy()
        server.stop()
        server.close()
