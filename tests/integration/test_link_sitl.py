"""The link layer against the real SITL over loopback UDP, directly and through the fault relay.

Truth: the SITL's documented parameter table (docs/contracts.md) and the simulation's own gains
(``Simulation.gains``), read in-process after each write.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from groundtune.errors import LinkLost, ParamRejected, ParamTimeout, ScenarioError
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = pytest.mark.integration

DOCUMENTED = {"RC2_MIN": 1000, "RC2_TRIM": 1500, "RC2_MAX": 2000, "SERVO2_MIN": 1000,
              "SERVO2_TRIM": 1500, "SERVO2_MAX": 2000, "STK_ELEV_MAX": 25, "SERVO2_DEFL": 25,
              "SAS_KALPHA": 0.0, "SAS_KQ": 0.0}


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


class Sitl:
    def __init__(self, target: tuple[str, int], key: bytes | None = None) -> None:
        self.sim = make_simulation(seed=1)
        self.server = SitlServer(ServerConfig(udp_target=target, speedup=1.0, seed=1,
                                              signing_key=key), sim=self.sim)
        self.server.start()

    def close(self) -> None:
        self.server.stop()
        self.server.close()


@pytest.fixture
def direct() -> Iterator[tuple[Sitl, Connection]]:
    port = free_udp_port()
    sitl = Sitl(("127.0.0.1", port))
    conn = Connection(f"udpin:127.0.0.1:{port}")
    conn.wait_vehicle(5.0)
    yield sitl, conn
    conn.close()
    sitl.close()


def test_read_all_parameters_match_the_documented_table(direct: tuple[Sitl, Connection]) -> None:
    _, conn = direct
    params = ParamIO(conn).read_all()
    v = conn.vehicle
    assert v is not None and (v.system_id, v.component_id) == (1, 1)
    for name, value in DOCUMENTED.items():
        assert params[name].value == pytest.approx(value), name
    assert {e.index for e in params.values()} == set(range(len(params)))


def test_write_gain_takes_effect_and_errors_are_clear(direct: tuple[Sitl, Connection]) -> None:
    sitl, conn = direct
    pio = ParamIO(conn)
    assert pio.write("SAS_KQ", 0.12) == pytest.approx(0.12, rel=1e-6)
    assert sitl.sim.gains[1] == pytest.approx(0.12, rel=1e-6)
    assert pio.write("SAS_KALPHA", 0.8) == pytest.approx(0.8, rel=1e-6)
    assert sitl.sim.gains == pytest.approx((0.8, 0.12), rel=1e-6)
    with pytest.raises(ParamRejected, match="NO_SUCH_PARAM.*does not exist"):
        pio.write("NO_SUCH_PARAM", 1.0)
    with pytest.raises(ParamRejected, match="SAS_KQ = 50.0.*out of range"):
        pio.write("SAS_KQ", 50.0)
    assert sitl.sim.gains[1] == pytest.approx(0.12, rel=1e-6)  # nothing changed
    assert pio.read("SAS_KQ") == pytest.approx(0.12, rel=1e-6)


def test_calibration_is_read_from_the_vehicle(direct: tuple[Sitl, Connection]) -> None:
    from groundtune.link.profiles import load_profile

    _, conn = direct
    names = load_profile("sitl").calibration_params() + ["RC2_REVERSED"]  # not on the SITL
    cal = ParamIO(conn, timeout_s=0.5).read_calibration(names)
    assert cal == {k: float(v) for k, v in DOCUMENTED.items() if k in names}


FAULTS = Faults(drop=0.2, duplicate=0.1, reorder=0.1, corrupt=0.02, delay_s=(0.0, 0.03),
                reorder_s=0.06)


def test_writes_through_a_faulty_link_end_confirmed_or_clearly_failed() -> None:
    relay = FaultRelay(("127.0.0.1", 1), to_target=FAULTS, from_target=FAULTS, seed=7)
    sitl = Sitl(relay.address)
    relay.target = sitl.server.udp_address  # type: ignore[assignment]
    relay.start()
    conn = Connection(f"udpout:{relay.address[0]}:{relay.address[1]}")
    try:
        conn.wait_vehicle(8.0)
        # the setup's read-all with the session's 10 tries (groundtune.session.app.PARAM_TRIES):
        # with 5, a parameter the list lost was re-read in vain in about 1 of 12 runs (each try
        # through 20 % loss each way and 2 % corruption answers ~60 %)
        params = ParamIO(conn, timeout_s=0.6, tries=10, min_set_interval_s=0.05).read_all()
        pio = ParamIO(conn, timeout_s=0.6, tries=5, min_set_interval_s=0.05)
        for name, value in DOCUMENTED.items():
            assert params[name].value == pytest.approx(value), name
        confirmed, failed = 0, 0
        for i in range(12):
            name = ("SAS_KQ", "SAS_KALPHA")[i % 2]
            value = round(0.05 * (i + 1), 3)
            try:
                echoed = pio.write(name, value)
            except (ParamTimeout, ParamRejected) as err:
                failed += 1
                assert name in str(err)
                continue
            confirmed += 1
            assert echoed == pytest.approx(value, rel=1e-4)
            gain = sitl.sim.gains[1 - i % 2]  # gains = (k_alpha, k_q)
            assert gain == pytest.approx(value, rel=1e-4)  # never silently wrong
        assert confirmed >= 9, (confirmed, failed)
        up, down = relay.stats["up"], relay.stats["down"]
        assert up.dropped > 0 and down.dropped > 0 and down.duplicated > 0 and down.reordered > 0
    finally:
        conn.close()
        relay.stop()
        sitl.close()


def test_link_loss_is_detected_and_recovers() -> None:
    relay = FaultRelay(("127.0.0.1", 1), from_target=Faults(cuts=((1.5, 2.5),)), seed=3)
    sitl = Sitl(relay.address)
    relay.target = sitl.server.udp_address  # type: ignore[assignment]
    relay.start()
    conn = Connection(f"udpout:{relay.address[0]}:{relay.address[1]}", link_timeout_s=1.2)
    try:
        conn.wait_vehicle(5.0)
        conn.check_link()
        lost_at = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 6.0:
            conn.pump(0.1)
            if lost_at is None and not conn.link_ok:
                lost_at = time.monotonic() - t0
                with pytest.raises(LinkLost, match="silent for"):
                    conn.check_link()
            if lost_at is not None and conn.link_ok:
                break
        assert lost_at is not None and conn.link_ok
    finally:
        conn.close()
        relay.stop()
        sitl.close()


def _key_file(tmp_path: Path, key: bytes, mode: int) -> Path:
    path = tmp_path / "key.bin"
    path.write_bytes(key)
    os.chmod(path, mode)
    return path


def test_signed_link(tmp_path: Path) -> None:
    key = bytes(range(1, 33))
    port = free_udp_port()
    sitl = Sitl(("127.0.0.1", port), key=key)
    keyfile = _key_file(tmp_path, key, 0o600)
    conn: Any = Connection(f"udpin:127.0.0.1:{port}", signing_key=keyfile)
    try:
        conn.wait_vehicle(5.0)
        assert ParamIO(conn).write("SAS_KQ", 0.2) == pytest.approx(0.2, rel=1e-6)
        assert sitl.sim.gains[1] == pytest.approx(0.2, rel=1e-6)
        conn.close()
        conn = Connection(f"udpin:127.0.0.1:{port}")  # no key: the vehicle refuses our writes
        conn.wait_vehicle(5.0)
        with pytest.raises(ParamTimeout, match="SAS_KQ"):
            ParamIO(conn, timeout_s=0.3, tries=2).write("SAS_KQ", 0.4)
        assert sitl.sim.gains[1] == pytest.approx(0.2, rel=1e-6)
    finally:
        conn.close()
        sitl.close()
    wrong = tmp_path / "wrong.bin"
    wrong.write_bytes(bytes(32))
    os.chmod(wrong, 0o600)
    port2 = free_udp_port()
    sitl2 = Sitl(("127.0.0.1", port2), key=key)
    conn = Connection(f"udpin:127.0.0.1:{port2}", signing_key=wrong)
    try:  # every vehicle packet fails our signature check: no vehicle at all
        with pytest.raises(LinkLost, match="no vehicle heartbeat"):
            conn.wait_vehicle(1.5)
        assert conn.signing_rejects > 0
    finally:
        conn.close()
        sitl2.close()
    loose = _key_file(tmp_path, key, 0o644)
    with pytest.raises(ScenarioError, match="chmod 600"):
        Connection(f"udpin:127.0.0.1:{free_udp_port()}", signing_key=loose)


def test_tcp_link_reads_parameters_and_sets_stream_rates() -> None:
    sim = make_simulation(seed=1)
    server = SitlServer(ServerConfig(udp_target=None, tcp=("127.0.0.1", 0), seed=1), sim=sim)
    server.start()
    host, port = server.tcp_address  # type: ignore[misc]
    conn = Connection(f"tcp:{host}:{port}")
    try:
        conn.wait_vehicle(5.0)
        assert ParamIO(conn).read("RC2_TRIM") == 1500.0
        conn.request_streams({"ATTITUDE": 10.0})
        conn.pump(0.5)  # let the new rate settle
        times: list[float] = []
        conn.add_listener(lambda m: times.append(m.time_boot_ms / 1000)
                          if m.get_type() == "ATTITUDE" else None)
        conn.pump(1.5)
        assert len(times) > 5
        rate = (len(times) - 1) / (times[-1] - times[0])
        assert rate == pytest.approx(10.0, rel=0.1)
    finally:
        conn.close()
        server.stop()
        server.close()


@pytest.mark.parametrize(
    ("content", "expected"),
    [(bytes(range(32)), bytes(range(32))), (bytes(range(32)).hex().encode(), bytes(range(32))),
     (b"my passphrase\n", __import__("hashlib").sha256(b"my passphrase").digest())],
)
def test_signing_key_formats(tmp_path: Path, content: bytes, expected: bytes) -> None:
    from groundtune.link.connection import load_signing_key

    path = tmp_path / "k"
    path.write_bytes(content)
    os.chmod(path, 0o600)
    assert load_signing_key(path) == expected
