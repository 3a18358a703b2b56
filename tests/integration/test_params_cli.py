"""``groundtune params export|apply`` over real loopback MAVLink against the SITL.

Truth: the journal's final gains (the tuner's stop decision in examples/paper_session) and the
SITL's in-process gains after the writes, read back again over MAVLink.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundtune.cli import main
from groundtune.commands.params import journal_final_gains
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

pytestmark = pytest.mark.integration

JOURNAL = Path(__file__).parents[2] / "examples" / "paper_session" / "journal.jsonl"


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


class Vehicle:
    """The SITL sending to a fresh loopback port; each CLI call listens there (udpin)."""

    def __init__(self) -> None:
        self.port = _free_port()
        self.url = f"udpin:127.0.0.1:{self.port}"
        self.server = SitlServer(ServerConfig(udp_target=("127.0.0.1", self.port), speedup=1.0,
                                              seed=1), sim=make_simulation(seed=1))
        self.server.start()

    def read_back(self, names: list[str]) -> dict[str, float]:
        with Connection(self.url) as conn:
            conn.wait_vehicle(10.0)
            pio = ParamIO(conn, timeout_s=2.0)
            return {n: pio.read(n) for n in names}

    def close(self) -> None:
        self.server.stop()
        self.server.close()


@pytest.fixture
def vehicle() -> Iterator[Vehicle]:
    v = Vehicle()
    yield v
    v.close()


@pytest.mark.parametrize("suffix", [".params", ".param"])
def test_export_apply_read_back_equals_the_journal_gains(vehicle: Vehicle, tmp_path: Path,
                                                        suffix: str,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    _, final = journal_final_gains(JOURNAL)
    assert final["SAS_KQ"] > 0.05  # a tuned value, far from the SITL's 0 start
    path = tmp_path / f"tuned{suffix}"
    assert main(["params", "export", "--journal", str(JOURNAL), "--out", str(path)]) == 0
    assert ("\t" in path.read_text()) == (suffix == ".params")
    assert main(["params", "apply", str(path), "--connect", vehicle.url]) == 0
    back = vehicle.read_back(list(final))
    for name, value in final.items():
        assert back[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name
    assert vehicle.server.sim.gains == pytest.approx(tuple(final.values()), rel=1e-6)
    # and the vehicle's current values export to the same file content, value for value
    again = tmp_path / f"vehicle{suffix}"
    assert main(["params", "export", "--connect", vehicle.url, "--out", str(again)]) == 0
    from groundtune.link.param_files import read_param_file
    assert read_param_file(again).values == pytest.approx(final, rel=1e-6)


@pytest.mark.parametrize(("line", "words"), [
    ("THR_MAX,80", ["THR_MAX", "not a gain", "SAS_KALPHA, SAS_KQ"]),
    ("SAS_KQ,0.9", ["SAS_KQ = 0.9", "outside", "[-0.1, 0.2]"]),
    ("SAS_KQ,lots", ["SAS_KQ", "'lots'", "not a number"]),
])
def test_apply_refuses_the_whole_file_and_writes_nothing(vehicle: Vehicle, tmp_path: Path,
                                                        line: str, words: list[str],
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.param"
    path.write_text(f"SAS_KALPHA,-0.15\n{line}\n")  # a valid first line: not written either
    before = vehicle.server.sim.gains
    for extra in ([], ["--dry-run"]):
        status = main(["params", "apply", str(path), "--connect", vehicle.url, *extra])
        err = capsys.readouterr().err
        assert status == 2 and all(w in err for w in words), err
    assert vehicle.server.sim.gains == before
    assert vehicle.read_back(["SAS_KALPHA", "SAS_KQ"]) == {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0}


def test_dry_run_shows_the_change_and_writes_nothing(vehicle: Vehicle, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "g.params"
    path.write_text("1\t1\tSAS_KQ\t0.05\t9\n")
    assert main(["params", "apply", str(path), "--connect", vehicle.url, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "SAS_KQ: 0.0 -> 0.05" in out and "nothing written" in out
    assert vehicle.server.sim.gains == (0.0, 0.0)
    assert main(["params", "apply", str(path), "--dry-run"]) == 0  # no vehicle: the check only
    assert main(["params", "apply", str(path)]) == 2  # a real apply needs a vehicle
