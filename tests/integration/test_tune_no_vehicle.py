"""``groundtune tune --connect`` where no vehicle ever answers: one clear error line, status 2,
no run folder left behind, and ``--resume`` refusing journals that cannot be resumed.

Before: a refused TCP connection printed pymavlink's ``[Errno 111] Connection refused sleeping``
lines first, the run folder (journal, tlog, .rrd) stayed, and ``--resume`` on its journal flew
the built-in SITL and exited 0.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from groundtune.cli import main

pytestmark = pytest.mark.integration

JOURNAL = Path(__file__).parents[2] / "examples" / "paper_session" / "journal.jsonl"


def _closed_port(kind: int) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def test_a_refused_tcp_connection_is_one_line_and_leaves_no_run_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    url = f"tcp:127.0.0.1:{_closed_port(socket.SOCK_STREAM)}"
    status = main(["tune", "--connect", url, "--out", str(run)])
    out, err = capsys.readouterr()
    assert status == 2
    assert "sleeping" not in out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and url in lines[0] and "Connection refused" in lines[0], err
    assert not run.exists()


@pytest.mark.slow
def test_no_heartbeat_within_the_timeout_leaves_no_run_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "nested" / "run"
    url = f"udpin:127.0.0.1:{_closed_port(socket.SOCK_DGRAM)}"
    assert main(["tune", "--connect", url, "--out", str(run)]) == 2
    assert "no vehicle heartbeat" in capsys.readouterr().err
    assert not run.exists() and (tmp_path / "nested").exists()  # only what this run made


def test_an_existing_out_folder_is_kept(tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("the operator's file")
    url = f"tcp:127.0.0.1:{_closed_port(socket.SOCK_STREAM)}"
    assert main(["tune", "--connect", url, "--out", str(tmp_path)]) == 2
    assert (tmp_path / "mine.txt").exists()


def test_resume_refuses_a_journal_that_never_reached_a_vehicle(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = JOURNAL.read_text().splitlines()[0]
    obj = json.loads(header)
    obj["data"]["options"]["connect"] = "udpin:127.0.0.1:14550"
    journal = tmp_path / "journal.jsonl"
    journal.write_text(json.dumps(obj) + "\n")
    status = main(["tune", "--resume", str(journal), "--connect", "udpin:127.0.0.1:9"])
    err = capsys.readouterr().err
    assert status == 2 and "no session start" in err and "nothing to resume" in err


def test_resume_refuses_to_continue_a_vehicle_session_on_the_built_in_sitl(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = JOURNAL.read_text().splitlines()[:12]
    obj = json.loads(lines[0])
    obj["data"]["options"]["connect"] = "udpin:127.0.0.1:14550"
    journal = tmp_path / "journal.jsonl"
    journal.write_text("\n".join([json.dumps(obj), *lines[1:]]) + "\n")
    status = main(["tune", "--resume", str(journal)])
    err = capsys.readouterr().err
    assert status == 2 and "--connect udpin:127.0.0.1:14550" in err and "built-in SITL" in err
    assert not (tmp_path / "session-resumed.rrd").exists()


def test_a_missing_serial_device_is_one_line_not_a_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # before pyserial was a dependency: ModuleNotFoundError: No module named 'serial', exit 1
    run = tmp_path / "run"
    device = str(tmp_path / "ttyUSB_absent")
    assert main(["tune", "--connect", device, "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and device in err and "Traceback" not in err, err
    assert not run.exists()
