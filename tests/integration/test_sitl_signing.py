"""MAVLink 2 signing of the SITL endpoint over real loopback UDP."""

from __future__ import annotations

import hashlib
import os
import socket
import time
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from groundtune.errors import ScenarioError  # noqa: E402
from sitl_bridge.server.cli import load_signing_key  # noqa: E402
from sitl_bridge.server.client import UdpClient, serving  # noqa: E402
from sitl_bridge.server.transport import signing_timestamp_now  # noqa: E402

pytestmark = pytest.mark.integration

KEY = hashlib.sha256(b"groundtune test key").digest()
WRONG_KEY = hashlib.sha256(b"not the key").digest()


class RawSender:
    """Packs messages (unsigned or signed with any key) and sends them from its own socket."""

    def __init__(self, dest: tuple[str, int], key: bytes | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = dest
        self.mav = mavlink.MAVLink(None, 250, 190)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 3
            self.mav.signing.timestamp = signing_timestamp_now()

    def send(self, msg: Any) -> None:
        self.sock.sendto(bytes(msg.pack(self.mav)), self.dest)
        self.mav.seq = (self.mav.seq + 1) % 256

    def close(self) -> None:
        self.sock.close()


def echo_of(client: UdpClient, name: str, timeout_s: float = 0.6) -> Any:
    return client.wait_type("PARAM_VALUE", timeout_s, lambda m: m.param_id == name)


def test_key_file_formats(tmp_path: Path) -> None:
    raw, hexfile, phrase = tmp_path / "k.bin", tmp_path / "k.hex", tmp_path / "k.txt"
    raw.write_bytes(KEY)
    hexfile.write_text(KEY.hex() + "\n")
    phrase.write_text("groundtune test key\n")
    for f in (raw, hexfile, phrase):
        f.chmod(0o600)
    assert load_signing_key(raw) == load_signing_key(hexfile) == load_signing_key(phrase) == KEY


def test_the_sitl_refuses_a_key_file_others_can_read(tmp_path: Path) -> None:
    path = tmp_path / "k.bin"
    path.write_bytes(KEY)
    path.chmod(0o644)
    with pytest.raises(ScenarioError, match="chmod 600"):
        load_signing_key(path)


def test_unsigned_refused_signed_accepted() -> None:
    client = UdpClient(signing_key=KEY)  # rejects unsigned replies: the vehicle must sign
    with serving(client, speedup=5.0, signing_key=KEY, standin=True) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        assert server.udp_address is not None
        unsigned = RawSender(server.udp_address, None)
        wrong = RawSender(server.udp_address, WRONG_KEY)
        client.drain()
        unsigned.send(unsigned.mav.param_set_encode(1, 1, b"SAS_KQ", 0.5, 9))
        wrong.send(wrong.mav.param_set_encode(1, 1, b"SAS_KQ", 0.75, 9))
        unsigned.send(unsigned.mav.command_long_encode(1, 1, 31010, 0, 3, 2, 1, 0, 0, 0, 0))
        unsigned.send(unsigned.mav.manual_control_encode(1, 500, 0, 500, 0, 0))
        assert echo_of(client, "SAS_KQ") is None
        assert server.params.get("SAS_KQ") == 0.0 and server.sim.gains == (0.0, 0.0)
        assert not server.sim.excitation_active and server.sim.sensors().eta_rad == 0.0
        assert server.signing.rejected == 4
        status = client.wait_type("SYS_STATUS", 3.0, lambda m: m.errors_count1 > 0)
        assert status is not None and status.errors_count1 == 4
        client.mav.param_set_send(1, 1, b"SAS_KQ", 0.5, 9)
        echo = echo_of(client, "SAS_KQ", 2.0)
        assert echo is not None and echo.param_value == 0.5 and echo.get_signed()
        assert server.sim.gains == (0.0, 0.5)
        unsigned.close()
        wrong.close()
    client.close()


def test_unsigned_reads_are_still_answered() -> None:
    client = UdpClient()  # unsigned client against a signing vehicle
    with serving(client, speedup=5.0, signing_key=KEY, standin=True) as server:
        assert client.wait_type("HEARTBEAT", 3.0) is not None
        client.mav.param_request_read_send(1, 1, b"SAS_KQ", -1)
        assert echo_of(client, "SAS_KQ", 2.0) is not None
        client.mav.param_set_send(1, 1, b"SAS_KQ", 0.5, 9)
        time.sleep(0.3)
        assert server.params.get("SAS_KQ") == 0.0 and server.signing.rejected == 1
    client.close()
