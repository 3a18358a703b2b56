"""``groundtune replay FILE.tlog --serve``: the recording is written, served with the Rerun web
viewer on 127.0.0.1 until SIGINT, and the server is gone afterwards."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from groundtune.session.builtin_sitl import free_udp_port

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper_session"


def _free_tcp_port() -> int:
    while True:
        port = free_udp_port()
        with socket.socket() as a, socket.socket() as b:
            try:
                a.bind(("127.0.0.1", port))
                b.bind(("127.0.0.1", port + 1))
                return port
            except OSError:
                continue


@pytest.mark.integration
@pytest.mark.slow
def test_replay_serves_its_recording_until_interrupted(tmp_path: Path) -> None:
    for name in ("flight.tlog", "journal.jsonl"):
        shutil.copy(EXAMPLE / name, tmp_path / name)
    port = _free_tcp_port()
    env = dict(os.environ, RERUN_ANALYTICS="0", MAVLINK20="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundtune", "replay", str(tmp_path / "flight.tlog"), "--serve",
         "--web-port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env)
    try:
        assert proc.stderr is not None
        line, end = "", time.monotonic() + 120
        while "serving" not in line and time.monotonic() < end:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, "replay exited before serving"
        match = re.search(r"at (http://127\.0\.0\.1:\d+/\?url=\S+)", line)
        assert match is not None, line
        assert (tmp_path / "flight.rrd").stat().st_size > 1000  # written beside the tlog
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
            assert resp.status == 200
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0, out
        assert "baseline" in out or "maneuver" in out.lower()  # the table was printed
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", port)) != 0  # the server is gone
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
