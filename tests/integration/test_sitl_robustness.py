"""The endpoint as a subprocess (``groundtune sitl``): listening line, garbage, truncated frames,
floods, TCP clients, clean exit on SIGTERM/SIGINT."""

from __future__ import annotations

import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from groundtune.evaluation.sim_setup import sim_config
from sitl_bridge.server.client import UdpClient  # noqa: E402

pytestmark = pytest.mark.integration

LINE = re.compile(r"udp=127\.0\.0\.1:(\d+) target=127\.0\.0\.1:(\d+) tcp=127\.0\.0\.1:(\d+)")


def start_cli(args: list[str]) -> tuple[subprocess.Popen[str], re.Match[str]]:
    env = dict(os.environ, MAVLINK20="1")
    proc = subprocess.Popen([sys.executable, "-m", "groundtune", "sitl", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    match = LINE.search(line)
    assert match is not None, (line, proc.stderr.read() if proc.poll() is not None else "")
    return proc, match


@pytest.fixture(scope="module")
def vehicle() -> Iterator[tuple[UdpClient, subprocess.Popen[str], int, int]]:
    client = UdpClient()
    proc, match = start_cli(["--udp", f"127.0.0.1:{client.port}", "--tcp", "0", "--speedup",
                             "10", "--seed", "4", "--headless"])
    assert int(match.group(2)) == client.port
    assert client.wait_type("HEARTBEAT", 5.0) is not None
    yield client, proc, int(match.group(1)), int(match.group(3))
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    client.close()


def vehicle_time(client: UdpClient, timeout_s: float = 2.0) -> float:
    msg = client.wait_type("ATTITUDE", timeout_s)
    assert msg is not None, "no telemetry"
    return float(msg.time_boot_ms) / 1000.0


def garbage_datagrams(rng: random.Random) -> Iterator[bytes]:
    mav = mavlink.MAVLink(None, 200, 1)
    good = bytes(mav.param_request_read_encode(1, 1, b"SAS_KQ", -1).pack(mav))
    while True:
        yield rng.randbytes(rng.randint(1, 300))
        yield good[: rng.randint(1, len(good) - 1)]  # truncated
        yield bytes([0xFD]) + rng.randbytes(40)  # plausible header, junk body
        yield good[:5] + bytes([b ^ 0xFF for b in good[5:9]]) + good[9:]  # corrupt CRC
        yield bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav))  # a valid flood message


def test_garbage_truncation_and_flood_do_not_stall(
        vehicle: tuple[UdpClient, subprocess.Popen[str], int, int]) -> None:
    client, proc, udp_port, _ = vehicle
    rng = random.Random(7)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    source = garbage_datagrams(rng)
    b0_vehicle, b0_wall = vehicle_time(client), time.monotonic()
    client.collect(1.0)
    t0_vehicle, t0_wall = vehicle_time(client), time.monotonic()
    baseline_rate = (t0_vehicle - b0_vehicle) / (t0_wall - b0_wall)  # vehicle s per wall s
    sent = 0
    sock.sendto(rng.randbytes(65000), ("127.0.0.1", udp_port))  # one huge datagram
    # at least 1.5 s and 10 000 datagrams (a loaded machine sent only 9 400 in 1.5 s)
    while (time.monotonic() - t0_wall < 1.5 or sent < 10_000) and time.monotonic() - t0_wall < 30:
        for _ in range(200):
            sock.sendto(next(source), ("127.0.0.1", udp_port))
        sent += 200
        client.drain()
    client.drain()
    elapsed_vehicle = vehicle_time(client) - t0_vehicle
    elapsed_wall = time.monotonic() - t0_wall
    sock.close()
    assert proc.poll() is None and sent >= 10_000
    # the flood may cost some speed, never a stall (relative to this machine's current load)
    assert baseline_rate > 2.0
    assert elapsed_vehicle / elapsed_wall > 0.5 * baseline_rate
    echo = None
    for _ in range(3):  # as a GCS does: the flood may still fill the vehicle's socket buffer
        client.mav.param_set_send(1, 1, b"SAS_KALPHA", -0.04, 9)
        echo = client.wait_type("PARAM_VALUE", 1.0, lambda m: m.param_id == "SAS_KALPHA")
        if echo is not None:
            break
    assert echo is not None and echo.param_value == pytest.approx(-0.04, rel=1e-6)
    status = client.wait_type("SYS_STATUS", 3.0)
    assert status is not None and status.errors_comm > 0  # garbage counted


def test_tcp_client_garbage_then_param_read(
        vehicle: tuple[UdpClient, subprocess.Popen[str], int, int]) -> None:
    _, proc, _, tcp_port = vehicle
    mav = mavlink.MAVLink(None, 254, 190)
    mav.robust_parsing = True
    with socket.create_connection(("127.0.0.1", tcp_port), timeout=2.0) as sock:
        sock.sendall(random.Random(3).randbytes(5000))
        sock.sendall(bytes(mav.param_request_read_encode(1, 1, b"RC2_TRIM", -1).pack(mav)))
        found: list[Any] = []
        deadline = time.monotonic() + 3.0
        while not found and time.monotonic() < deadline:
            for msg in mav.parse_buffer(sock.recv(65536)) or []:
                if msg.get_type() == "PARAM_VALUE" and msg.param_id == "RC2_TRIM":
                    found.append(msg)
    assert found and found[0].param_value == 1500.0
    # a client that connects and vanishes mid-frame must not matter either
    with socket.create_connection(("127.0.0.1", tcp_port), timeout=2.0) as sock:
        sock.sendall(bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav))[:7])
    time.sleep(0.2)
    assert proc.poll() is None


def test_clean_exit_on_sigterm_and_sigint() -> None:
    args = ["--udp", "127.0.0.1:9", "--tcp", "0", "--speedup", "max", "--standin", "--headless"]
    procs = [start_cli(args)[0] for _ in range(2)]
    time.sleep(0.3)
    for proc, sig in zip(procs, (signal.SIGTERM, signal.SIGINT), strict=True):
        proc.send_signal(sig)
    for proc in procs:
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err
        assert "stopped at vehicle time" in out


def test_scanner_recovers_every_good_frame_after_garbage() -> None:
    from sitl_bridge.server.transport import FrameScanner

    rng = random.Random(11)
    sender = mavlink.MAVLink(None, 200, 1)
    frames = [bytes(sender.param_request_read_encode(1, 1, f"P{k}".encode(), k).pack(sender))
              for k in range(200)]
    stream = b"".join(rng.randbytes(rng.randint(0, 120)) + f for f in frames)
    parser = mavlink.MAVLink(None, 1, 1)
    scanner = FrameScanner(parser)
    got = []
    for k in range(0, len(stream), 97):  # arbitrary TCP segmentation
        got += scanner.feed(stream[k:k + 97], datagram=False)
    got += scanner.feed(bytes(300), datagram=False)  # completes a bogus header's claimed length
    indices = [m.param_index for m in got if m.get_type() == "PARAM_REQUEST_READ"]
    assert indices == list(range(200))
    assert scanner.errors > 0


def test_fast_framing_is_byte_identical_to_pymavlink() -> None:
    from sitl_bridge.params import ParamServer
    from sitl_bridge.server._standin import StandinSim
    from sitl_bridge.server.telemetry import STREAM_NAMES, Frame, encode_stream, stream_message
    from sitl_bridge.server.transport import frame_values

    sim = StandinSim(seed=2)
    sim.advance(0.5)
    frame = Frame(0.5, ParamServer(), 3, 1.7e9, {"parse_errors": 7, "tx_dropped": 70000}, 12)
    mav = mavlink.MAVLink(None, 1, 1)
    for seq, msg_id in enumerate(STREAM_NAMES):
        values = encode_stream(msg_id, sim.sensors(), frame)
        mav.seq = seq
        reference = bytes(stream_message(msg_id, values).pack(mav))
        assert frame_values(msg_id, values, seq) == reference, STREAM_NAMES[msg_id]


def test_scenario_start_gains_become_the_sas_parameters() -> None:
    client = UdpClient()
    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "nonzero_start.toml"
    env = dict(os.environ, MAVLINK20="1")
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", "serve", "--scenario",
                             str(scenario), "--udp", f"127.0.0.1:{client.port}", "--headless"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        from groundtune.session.scenario import load_scenario

        loaded = load_scenario(scenario)
        line = proc.stdout.readline()
        assert f"seed={loaded.seeds['sim']} " in line, line
        assert client.wait_type("HEARTBEAT", 10.0) is not None
        values = {}
        for name in ("SAS_KALPHA", "SAS_KQ"):
            client.mav.param_request_read_send(1, 1, name.encode(), -1)
            msg = client.wait_type("PARAM_VALUE", 2.0, lambda m, n=name: m.param_id == n)
            assert msg is not None
            values[name] = msg.param_value
        expected = sim_config(loaded)
        assert (expected.k_alpha, expected.k_q) != (0.0, 0.0)
        assert values == pytest.approx({"SAS_KALPHA": expected.k_alpha, "SAS_KQ": expected.k_q},
                                       rel=1e-6)
    finally:
        proc.terminate()
        proc.communicate(timeout=15)
        client.close()
    assert proc.returncode == 0


def test_lockstep_waits_for_a_tcp_client_that_does_not_read() -> None:
    from sitl_bridge.server.server import ServerConfig, SitlServer, make_simulation

    server = SitlServer(ServerConfig(udp_target=None, tcp=("127.0.0.1", 0), speedup=math.inf),
                        sim=make_simulation(standin=True))
    assert server.tcp_address is not None
    server.start()
    try:
        with socket.create_connection(server.tcp_address, timeout=2.0) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
            # not reading: the vehicle must wait, not drop, once the socket buffers are full
            # (how long that takes depends on the load: 1 s was not enough at load 5)
            stalled_at, deadline = server.vehicle_time_s, time.monotonic() + 30.0
            while time.monotonic() < deadline:
                time.sleep(0.5)
                if server.vehicle_time_s == stalled_at:
                    break
                stalled_at = server.vehicle_time_s
            time.sleep(0.5)
            assert server.vehicle_time_s == stalled_at
            parser = mavlink.MAVLink(None, 254, 190)
            count, deadline = 0, time.monotonic() + 1.0
            while time.monotonic() < deadline:
                count += len(parser.parse_buffer(sock.recv(1 << 20)) or [])
            assert server.vehicle_time_s > stalled_at + 1.0  # resumes once read
    finally:
        server.stop()
        server.close()
    assert server.counters()["tx_dropped"] == 0 and count > 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.binary(max_size=80), st.integers(0, 0xFFFF)), min_size=1,
                max_size=12), st.integers(1, 300))
def test_scanner_property_frames_survive_any_garbage(chunks: list[tuple[bytes, int]],
                                                     segment: int) -> None:
    from sitl_bridge.server.transport import FrameScanner

    sender = mavlink.MAVLink(None, 200, 1)
    stream = b""
    for garbage, value in chunks:
        stream += garbage + bytes(sender.named_value_int_encode(value, b"N", value).pack(sender))
    stream += bytes(300)
    scanner = FrameScanner(mavlink.MAVLink(None, 1, 1))
    got = []
    for k in range(0, len(stream), segment):
        got += scanner.feed(stream[k:k + segment], datagram=False)
    values = [m.value for m in got if m.get_type() == "NAMED_VALUE_INT" and m.name == "N"]
    assert values == [v for _, v in chunks]
