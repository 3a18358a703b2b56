"""The Rerun web viewer as a local process: ``rerun --serve-web`` bound to 127.0.0.1.

:func:`start_web_server` starts it (a gRPC proxy that SDKs log to, and the web viewer's HTTP
server; optionally serving one .rrd file) and waits until both ports listen;
:func:`stop_web_server` stops its whole process group. Used by :class:`.rerun_sink.RerunSink`
(``serve_web``), ``groundtune replay --serve`` and ``scripts/screenshot_viewer.py``.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from groundtune.errors import GroundtuneError

__all__ = ["WebViewerError", "rerun_executable", "start_web_server", "stop_web_server"]


class WebViewerError(GroundtuneError, RuntimeError):
    """The rerun CLI is missing or its web server did not come up."""


def rerun_executable() -> str:
    """Path of the ``rerun`` CLI: the one beside this Python (the venv's), else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise WebViewerError("the rerun CLI was not found beside the Python or on PATH")
    return found


def start_web_server(
    grpc_port: int, web_port: int, rrd_path: str | Path | None = None, *, wait_s: float = 10.0
) -> subprocess.Popen[bytes]:
    """Start ``rerun --serve-web`` bound to 127.0.0.1 and wait until it listens.

    Parameters
    ----------
    grpc_port : port of the gRPC proxy that SDKs log to and web viewers read from.
    web_port : port of the HTTP server of the web viewer.
    rrd_path : serve this recording instead of acting as a proxy for live data.
    wait_s : how long to wait for both ports to accept connections [s].

    Returns
    -------
    The server process, leader of its own process group; stop it with :func:`stop_web_server`.
    """
    cmd = [
        rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
    ]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(
        [*cmd, *([str(rrd_path)] if rrd_path else [])],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the venv's `rerun` is a wrapper: stop its whole group
    )
    deadline = time.monotonic() + wait_s
    while not all(_listening(p) for p in (grpc_port, web_port)):
        if proc.poll() is not None or time.monotonic() > deadline:
            stop_web_server(proc)
            raise WebViewerError(
                f"rerun --serve-web did not listen on 127.0.0.1:{grpc_port} "
                f"and :{web_port} within {wait_s} s (ports in use?)"
            )
        time.sleep(0.1)
    return proc


def stop_web_server(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> None:
    """Stop a server from :func:`start_web_server` and its children (its process group)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=timeout_s)


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(0.2)
        return sock.connect_ex(("127.0.0.1", port)) == 0
