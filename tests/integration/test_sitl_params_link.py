"""The MAVLink parameter protocol of the SITL over real loopback UDP (pymavlink client)."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402

from sitl_bridge.params import PARAM_TABLE  # noqa: E402
from sitl_bridge.server.client import UdpClient, serving  # noqa: E402
from sitl_bridge.server.server import SitlServer  # noqa: E402

pytestmark = pytest.mark.integration

REAL32, DOES_NOT_EXIST, OUT_OF_RANGE = 9, 1, 2


@pytest.fixture(scope="module")
def link(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[UdpClient, SitlServer]]:
    client = UdpClient()
    params_file = Path(tmp_path_factory.mktemp("p")) / "sitl.parm"
    with serving(client, speedup=5.0, params_file=params_file) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        yield client, server
    client.close()


def read_all(client: UdpClient) -> dict[str, tuple[float, int, int, int]]:
    client.drain()
    client.mav.param_request_list_send(1, 1)
    out: dict[str, tuple[float, int, int, int]] = {}
    msg = client.wait_type("PARAM_VALUE", 2.0)
    while msg is not None:
        out[msg.param_id] = (msg.param_value, msg.param_type, msg.param_count, msg.param_index)
        msg = client.wait_type("PARAM_VALUE", 0.3)
    return out


def set_param(client: UdpClient, name: str, value: float) -> tuple[Any, Any]:
    """(PARAM_VALUE echo or None, PARAM_ERROR or None) of a PARAM_SET."""
    client.drain()
    client.mav.param_set_send(1, 1, name.encode(), value, REAL32)
    seen = []
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        msg = client.recv(0.05)
        if msg is not None and msg.get_type() in ("PARAM_VALUE", "PARAM_ERROR"):
            seen.append(msg)
            if msg.get_type() == "PARAM_VALUE":
                deadline = min(deadline, time.monotonic() + 0.2)
    echo = next((m for m in seen if m.get_type() == "PARAM_VALUE" and m.param_id == name), None)
    error = next((m for m in seen if m.get_type() == "PARAM_ERROR"), None)
    return echo, error


def test_full_list_is_the_table(link: tuple[UdpClient, SitlServer]) -> None:
    client, _ = link
    table = read_all(client)
    assert list(table) == [s.name for s in PARAM_TABLE]
    for index, spec in enumerate(PARAM_TABLE):
        value, ptype, count, idx = table[spec.name]
        assert (ptype, count, idx) == (int(spec.ptype), len(PARAM_TABLE), index)
        assert value == pytest.approx(spec.default, rel=1e-6)


def test_read_by_name_and_by_index(link: tuple[UdpClient, SitlServer]) -> None:
    client, _ = link
    client.drain()
    client.mav.param_request_read_send(1, 1, b"RC2_MAX", -1)
    by_name = client.wait_type("PARAM_VALUE", 1.0)
    assert by_name is not None and (by_name.param_id, by_name.param_value) == ("RC2_MAX", 2000)
    index = [s.name for s in PARAM_TABLE].index("STK_ELEV_MAX")
    client.mav.param_request_read_send(1, 1, b"", index)
    by_index = client.wait_type("PARAM_VALUE", 1.0)
    assert by_index is not None and (by_index.param_id, by_index.param_value) == (
        "STK_ELEV_MAX", 25.0)
    client.mav.param_request_read_send(1, 1, b"NO_SUCH", -1)
    err = client.wait_type("PARAM_ERROR", 1.0)
    assert err is not None and (err.param_id, err.error) == ("NO_SUCH", DOES_NOT_EXIST)


def test_set_sas_gain_is_echoed_and_reaches_the_plant(link: tuple[UdpClient, SitlServer]) -> None:
    client, server = link
    echo, error = set_param(client, "SAS_KQ", -0.0625)
    assert echo is not None and echo.param_value == -0.0625 and error is None
    assert server.sim.gains[1] == -0.0625
    echo, _ = set_param(client, "SAS_KALPHA", -0.04)
    assert echo is not None and echo.param_value == pytest.approx(-0.04, rel=1e-6)
    assert server.sim.gains == pytest.approx((-0.04, -0.0625), rel=1e-6)
    assert read_all(client)["SAS_KQ"][0] == -0.0625


def test_unknown_and_out_of_range_leave_the_table_unchanged(
        link: tuple[UdpClient, SitlServer]) -> None:
    client, server = link
    before = read_all(client)
    gains = server.sim.gains
    echo, error = set_param(client, "SAS_KQX", 0.1)
    assert echo is None and error is not None and error.error == DOES_NOT_EXIST
    echo, error = set_param(client, "SAS_KQ", 50.0)
    assert echo is not None and echo.param_value == before["SAS_KQ"][0]  # unchanged echo
    assert error is not None and error.error == OUT_OF_RANGE
    echo, error = set_param(client, "RC2_TRIM", 1500.5)  # not an integer
    assert echo is not None and echo.param_value == 1500.0 and error is not None
    assert read_all(client) == before
    assert server.sim.gains == gains


def test_parameter_file_save_and_load_by_command(link: tuple[UdpClient, SitlServer]) -> None:
    client, server = link
    set_param(client, "EXC_DUR", 12.5)
    client.command_long(245, 1.0)  # PREFLIGHT_STORAGE: save
    ack = client.wait_type("COMMAND_ACK", 1.0, lambda m: m.command == 245)
    assert ack is not None and ack.result == 0
    assert server.config.params_file is not None
    assert "EXC_DUR,12.5" in server.config.params_file.read_text()
    set_param(client, "EXC_DUR", 20.0)
    client.command_long(245, 0.0)  # load
    ack = client.wait_type("COMMAND_ACK", 1.0, lambda m: m.command == 245)
    assert ack is not None and ack.result == 0
    assert server.params.get("EXC_DUR") == 12.5
