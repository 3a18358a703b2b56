"""Security: signed links, intruders, key files, replay mode and the last write guard.

The vehicle is a SITL server in this process with a MAVLink 2 signing key; its true gains are
read from the simulation, never from the link. The ground station is the real
:class:`groundtune.link.connection.Connection` with the key file; the intruder is a second UDP
socket with its own pymavlink encoder (unsigned, wrongly signed, or replaying captured frames).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from groundtune.cli import main
from groundtune.errors import ReplayWriteRefused, ScenarioError
from groundtune.link._mav import mavlink
from groundtune.link.connection import Connection, load_signing_key
from groundtune.link.params_io import ParamIO
from groundtune.link.tlog import read_tlog
from groundtune.protocol import session as ses
from groundtune.session.app import LiveDriver, TuneOptions, _session, write_refusal
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = pytest.mark.integration

PAPER = SCENARIO_DIR / "paper_baseline.toml"
KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(100, 132))
SIGNED_FLAG = 0x01


def _key_file(tmp: Path, key: bytes, mode: int, name: str = "key.bin") -> Path:
    path = tmp / name
    path.write_bytes(key)
    os.chmod(path, mode)
    return path


class Vehicle:
    """A signed SITL server at 1x with telemetry to ``target``."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.sim = make_simulation(seed=3)
        self.server = SitlServer(ServerConfig(udp_target=target, speedup=1.0, seed=3,
                                              signing_key=KEY), sim=self.sim)
        self.server.start()

    @property
    def kq(self) -> float:
        return float(self.sim.gains[1])

    def close(self) -> None:
        self.server.stop()
        self.server.close()


class Intruder:
    """A second client on its own UDP socket; signs with ``key`` when given."""

    def __init__(self, dest: tuple[str, int], key: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = dest
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)  # impersonates the GCS
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = 7
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
            self.mav.signing.sign_outgoing = True

    def send_raw(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.dest)

    def param_set(self, name: str, value: float) -> None:
        msg = self.mav.param_set_encode(1, 1, name.encode(), value,
                                        mavlink.MAV_PARAM_TYPE_REAL32)
        self.send_raw(bytes(msg.pack(self.mav)))

    def command(self) -> None:
        msg = self.mav.command_long_encode(1, 1, 31010, 0, 1.0, 5.0, 10.0, 0.2, 2.0, 0, 0)
        self.send_raw(bytes(msg.pack(self.mav)))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def signed(tmp_path: Path) -> Iterator[tuple[Vehicle, Connection, list[bytes]]]:
    """The signed vehicle, the signed ground station (with a tlog), the frames it sent."""
    port = free_udp_port()
    v = Vehicle(("127.0.0.1", port))
    conn = Connection(f"udpin:127.0.0.1:{port}", signing_key=_key_file(tmp_path, KEY, 0o600),
                      tlog=tmp_path / "gcs.tlog")
    sent: list[bytes] = []
    inner = conn.master.mav.send_callback

    def capture(msg: Any, *args: Any) -> None:
        sent.append(bytes(msg.get_msgbuf()))
        inner(msg)

    conn.master.mav.set_send_callback(capture)
    try:
        conn.wait_vehicle(10.0)
        yield v, conn, sent
    finally:
        conn.close()
        v.close()


def _pump_while(conn: Connection, seconds: float) -> int:
    return conn.pump(seconds)


def test_unsigned_param_set_from_a_second_client_is_refused_while_the_session_continues(
        signed: tuple[Vehicle, Connection, list[bytes]]) -> None:
    v, conn, _ = signed
    params = ParamIO(conn)
    assert params.write("SAS_KQ", 0.05) == pytest.approx(0.05, rel=1e-6)
    before = v.server.signing.rejected_by_id.get(mavlink.MAVLINK_MSG_ID_PARAM_SET, 0)
    intruder = Intruder(v.server.udp_address)  # type: ignore[arg-type]
    wrong = Intruder(v.server.udp_address, key=OTHER_KEY)  # type: ignore[arg-type]
    try:
        for _ in range(5):
            intruder.param_set("SAS_KQ", 0.15)
            wrong.param_set("SAS_KQ", 0.16)
            intruder.command()
            received = _pump_while(conn, 0.1)
            assert received > 0  # telemetry keeps flowing to the signed ground station
        # the signed session goes on: its next write is confirmed and flies
        assert params.write("SAS_KQ", 0.07) == pytest.approx(0.07, rel=1e-6)
        _pump_while(conn, 0.3)
    finally:
        intruder.close()
        wrong.close()
    assert v.kq == pytest.approx(0.07, rel=1e-6)
    refused = v.server.signing.rejected_by_id.get(mavlink.MAVLINK_MSG_ID_PARAM_SET, 0) - before
    assert refused == 10  # 5 unsigned + 5 wrongly signed, none applied
    assert v.server.signing.rejected_by_id.get(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, 0) >= 5
    assert conn.link_ok


def test_the_ground_station_signs_everything_and_logs_no_key(
        signed: tuple[Vehicle, Connection, list[bytes]], tmp_path: Path) -> None:
    v, conn, sent = signed
    ParamIO(conn).write("SAS_KQ", 0.03)
    conn.request_streams({"ATTITUDE": 10.0})
    _pump_while(conn, 1.2)  # at least one ground heartbeat
    assert len(sent) >= 3
    unsigned = [f[:10].hex() for f in sent if not (f[0] == 0xFD and f[2] & SIGNED_FLAG)]
    assert not unsigned, unsigned
    assert v.server.signing.rejected == 0  # nothing of ours was refused
    conn.close()
    raw = (tmp_path / "gcs.tlog").read_bytes()
    assert KEY not in raw and KEY.hex().encode() not in raw
    entries = list(read_tlog(tmp_path / "gcs.tlog"))
    assert len(entries) > len(sent)
    assert all(not e.msg.get_signed() for e in entries if hasattr(e.msg, "get_signed"))
    assert all(e.msg.get_type() != "SETUP_SIGNING" for e in entries)


def test_a_replayed_signed_param_set_cannot_write(
        signed: tuple[Vehicle, Connection, list[bytes]]) -> None:
    v, conn, sent = signed
    params = ParamIO(conn)
    params.write("SAS_KQ", 0.11)
    captured = [f for f in sent if f[0] == 0xFD and int.from_bytes(f[7:10], "little")
                == mavlink.MAVLINK_MSG_ID_PARAM_SET]
    assert captured
    params.write("SAS_KQ", 0.02)
    intruder = Intruder(v.server.udp_address)  # type: ignore[arg-type]
    try:
        for frame in captured:  # byte-exact replays, correctly signed, from another address
            intruder.send_raw(frame)
        _pump_while(conn, 0.5)
    finally:
        intruder.close()
    assert v.kq == pytest.approx(0.02, rel=1e-6)


# -- key files ----------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_a_key_file_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    path = _key_file(tmp_path, KEY, mode)
    with pytest.raises(ScenarioError, match="chmod 600"):
        load_signing_key(path)


def test_a_private_key_file_is_read(tmp_path: Path) -> None:
    assert load_signing_key(_key_file(tmp_path, KEY, 0o600)) == KEY
    assert load_signing_key(_key_file(tmp_path, KEY, 0o400, "ro.bin")) == KEY


def test_the_command_line_takes_a_key_file_never_a_key(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"udpin:127.0.0.1:{free_udp_port()}"

    def tune(key_arg: str, run: str) -> tuple[int, str]:
        status = main(["tune", "--connect", url, "--no-rrd", "--out", str(tmp_path / run),
                       "--signing-key", key_arg])
        return status, capsys.readouterr().err

    status, err = tune(str(_key_file(tmp_path, KEY, 0o644)), "a")
    assert status == 2 and "chmod 600" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    # a key given as text is taken as a file name, which does not exist: refused, never used
    status, err = tune(KEY.hex(), "b")
    assert status == 2 and "cannot read signing key file" in err and "Traceback" not in err
    # the same run directory again: one clear error about the existing journal
    status, err = tune(KEY.hex(), "b")
    assert status == 2 and "already exists" in err and "Traceback" not in err


def test_the_journal_never_holds_the_key(tmp_path: Path) -> None:
    key_path = _key_file(tmp_path, KEY, 0o600)
    opts = TuneOptions(scenario=load_scenario(PAPER), scenario_path=PAPER,
                       connect="udpin:127.0.0.1:1", out_dir=tmp_path, signing_key=key_path)
    _, journal, path, _ = _session(opts, tmp_path)
    journal.close()
    text = path.read_text()
    assert KEY.hex() not in text and str(key_path) not in text and "signing" not in text


# -- replay mode --------------------------------------------------------------------------------
def test_replay_mode_never_writes() -> None:
    scenario = load_scenario(PAPER)
    session = ses.Session(scenario.session_config(mode="replay"))
    cmds = session.handle(ses.Start(0.0, (("SAS_KALPHA", -0.02), ("SAS_KQ", 0.01))))
    assert any(isinstance(c, ses.ExpectGains) for c in cmds)
    assert not any(isinstance(c, (ses.WriteGains, ses.RevertGains)) for c in cmds)
    assert not any(isinstance(c, (ses.WriteGains, ses.RevertGains))
                   for c in session.handle(ses.OperatorAbort(1.0)))
    with pytest.raises(ReplayWriteRefused):
        session._write(ses.WriteGains((("SAS_KQ", 0.0),), 0))


def test_a_read_only_link_refuses_every_write(
        signed: tuple[Vehicle, Connection, list[bytes]]) -> None:
    v, conn, sent = signed
    kq = v.kq
    n = len(sent)
    with pytest.raises(ReplayWriteRefused, match="read-only"):
        ParamIO(conn, read_only=True).write("SAS_KQ", 0.19)
    param_sets = [f for f in sent[n:] if int.from_bytes(f[7:10], "little")
                  == mavlink.MAVLINK_MSG_ID_PARAM_SET]
    assert not param_sets
    assert v.kq == kq


# -- the last guard before a PARAM_SET --------------------------------------------------------
def test_write_refusal_allows_only_scenario_gains_within_bounds() -> None:
    sc = load_scenario(PAPER)  # SAS_KALPHA in [-0.5, 0.5], SAS_KQ in [-0.1, 0.2]
    backup = (("SAS_KALPHA", -0.02), ("SAS_KQ", 0.01))
    ok = ses.WriteGains((("SAS_KALPHA", 0.5), ("SAS_KQ", -0.1)), 1)
    assert write_refusal(ok, sc, backup) is None
    for values, name, word in [
        ((("SAS_KQ", 0.2000001),), "SAS_KQ", "outside"),
        ((("SAS_KALPHA", -0.6),), "SAS_KALPHA", "outside"),
        ((("SAS_KQ", float("nan")),), "SAS_KQ", "outside"),
        ((("SAS_KQ", float("inf")),), "SAS_KQ", "outside"),
        ((("SAS_KQ", 0.1), ("THR_MAX", 100.0)), "THR_MAX", "not a gain"),
    ]:
        refusal = write_refusal(ses.WriteGains(values, 1), sc, backup)
        assert refusal is not None and refusal[0] == name and word in refusal[1], refusal
    assert write_refusal(ses.RevertGains(backup, "abort"), sc, backup) is None
    bad_revert = ses.RevertGains((("SAS_KALPHA", 0.3), ("SAS_KQ", 0.01)), "abort")
    refusal = write_refusal(bad_revert, sc, backup)
    assert refusal is not None and "pre-session" in refusal[1]


class _FakeParams:
    def __init__(self) -> None:
        self.writes: list[tuple[str, float]] = []

    def write(self, name: str, value: float) -> float:
        self.writes.append((name, value))
        return value


class _FakeConn:
    link_timeout_s = 5.0

    def add_listener(self, fn: Any) -> None:
        pass

    def recv(self, timeout_s: float = 0.0) -> None:  # nothing waiting: no telemetry backlog
        return None

    def pump(self, seconds: float) -> int:
        return 0


class _FakeTel:
    latest_time_s = 10.0
    params: dict[str, float] = {}


class _FakeJournal:
    def record(self, *args: Any) -> None:
        pass


def test_the_driver_writes_nothing_the_guard_refuses() -> None:
    sc = load_scenario(PAPER)
    session = ses.Session(sc.session_config())
    first = session.handle(ses.Start(0.0, (("SAS_KALPHA", -0.02), ("SAS_KQ", 0.01))))
    write = next(c for c in first if isinstance(c, ses.WriteGains))
    params = _FakeParams()
    driver = LiveDriver(_FakeConn(), params, _FakeTel(), session, _FakeJournal(),  # type: ignore[arg-type]
                        sc, progress=lambda _s: None)
    # whatever the optimiser said, an out-of-bounds value for a pending gain is never sent
    evil = ses.WriteGains(tuple((n, 10.0 * (v + 1.0)) for n, v in write.values), write.maneuver)
    driver._write(evil)
    assert params.writes == []
    assert session.state is ses.State.REVERTING  # the session aborts and restores
    revert = [c for c in driver._queue if isinstance(c, ses.RevertGains)]
    assert revert and dict(revert[0].values) == {"SAS_KALPHA": -0.02, "SAS_KQ": 0.01}
    driver._write(revert[0])
    assert params.writes == [("SAS_KALPHA", -0.02), ("SAS_KQ", 0.01)]
    assert session.outcome is not None and session.outcome.state == "aborted"
    assert session.outcome.restored
