"""Start the built-in SITL (``python -m sitl_bridge serve``) as a background process.

``groundtune tune`` with no ``--connect`` uses it: a fresh sitl_bridge process on a free
loopback UDP port, flying the scenario's airframe and flight condition, stopped when the session
ends. It is a separate process, as a real vehicle is, so the ground station reaches it only over
MAVLink.

Unlike a real vehicle it waits for the ground station: started with ``--wait-for-reader``
:data:`READ_LEAD_S`, it holds its vehicle time while it is that far ahead of what the station
reports having read (:class:`ReadReporter`, NAMED_VALUE_INT ``GT_READ``; the protocol is in
``sitl_bridge.server.pacing``). Running at 20x real time beside a ground station that a loaded
machine does not schedule often enough, it would otherwise overflow the station's UDP receive
buffer and leave holes in the telemetry that refuse the maneuvers. ``--connect`` (a real
vehicle, or a SITL started by hand) sends no read reports and nothing waits.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from types import TracebackType
from typing import IO, Any, BinaryIO

from groundtune.errors import LinkError
from groundtune.link.connection import Connection

__all__ = ["BuiltinSitl", "ReadReporter", "free_udp_port", "READ_LEAD_S", "READ_REPORT_NAME"]

_READY_TIMEOUT_S = 180.0  # the first start compiles the airframe (numba), ~50 s on a loaded machine
READ_LEAD_S = 1.0  # vehicle seconds the SITL may run ahead of the read reports (~300 datagrams)
READ_REPORT_EVERY_S = 0.2  # vehicle seconds of telemetry read between two read reports
READ_REPORT_NAME = "GT_READ"  # = sitl_bridge.server.pacing.READ_REPORT_NAME
_STOPPED = re.compile(r"stopped at vehicle time ([0-9.]+) s after ([0-9.]+) s"
                      r"(?:, held ([0-9.]+) s)?")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


class BuiltinSitl:
    """A sitl_bridge process sending telemetry to ``127.0.0.1:port``.

    Parameters
    ----------
    scenario_path : the scenario file whose flight condition the SITL flies.
    speedup : vehicle seconds per wall second.
    seed : noise seed of the SITL.
    port : UDP port the ground station listens on (a free one when None).
    signing_key : key file; the SITL then refuses unsigned writes.
    log_path : where the SITL's output goes (a temporary file when None).
    """

    def __init__(self, scenario_path: Path, *, speedup: float = 20.0, seed: int = 1,
                 port: int | None = None, signing_key: Path | None = None,
                 log_path: Path | None = None) -> None:
        self.port = port if port is not None else free_udp_port()
        self.url = f"udpin:127.0.0.1:{self.port}"
        self._log_path = log_path
        self._cmd = [sys.executable, "-m", "sitl_bridge", "serve",
                     "--udp", f"127.0.0.1:{self.port}", "--speedup", f"{speedup:g}",
                     "--seed", str(seed), "--scenario", str(scenario_path), "--headless",
                     "--wait-for-reader", f"{READ_LEAD_S:g}"]
        if signing_key is not None:
            self._cmd += ["--signing-key", str(signing_key)]
        self._proc: subprocess.Popen[bytes] | None = None
        self._log: BinaryIO | None = None
        self._drainer: threading.Thread | None = None
        self.last_line = ""  # the SITL's last status line ("... stopped at vehicle time ...")

    def start(self) -> BuiltinSitl:
        """Start the process and wait until it says where it listens.

        Its status lines (stdout) and its errors (stderr) both go to ``log_path``.

        Raises
        ------
        LinkError
            If it exits or stays silent; the message ends with its last line of stderr (e.g.
            the scenario's unknown ``[sitl]`` key, which the SITL checks).
        """
        self._log = self._log_path.open("ab", buffering=0) if self._log_path else None
        log: IO[bytes] = self._log if self._log is not None else tempfile.TemporaryFile()
        env = dict(os.environ, MAVLINK20="1")
        self._proc = subprocess.Popen(self._cmd, stdout=subprocess.PIPE, stderr=log, env=env)
        try:
            self._wait_ready()
        except LinkError as err:
            if self._log_path is not None:
                text = self._log_path.read_bytes()
            else:
                log.seek(0)
                text = log.read()
            lines = [ln for ln in text.decode("utf-8", "replace").splitlines() if ln]
            raise LinkError(f"{err}: {lines[-1]}" if lines else str(err)) from None
        return self

    def _keep(self, line: bytes) -> None:
        if line.strip():
            self.last_line = line.decode("utf-8", "replace").strip()
        if self._log is not None and line:
            try:
                self._log.write(line)
            except (OSError, ValueError):
                pass  # log closed while stopping

    def _wait_ready(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        end = time.monotonic() + _READY_TIMEOUT_S
        while time.monotonic() < end:
            raw = self._proc.stdout.readline()
            self._keep(raw)
            line = raw.decode("utf-8", "replace")
            if "listening" in line:
                self._drainer = threading.Thread(target=self._drain, daemon=True)
                self._drainer.start()
                return
            if not line and self._proc.poll() is not None:
                break
        self.stop()
        raise LinkError(f"the built-in SITL did not start ({' '.join(self._cmd)})")

    def _drain(self) -> None:
        """Keep reading the SITL's status lines so its stdout pipe never fills."""
        proc = self._proc
        if proc is None or proc.stdout is None:
            return
        try:
            for line in iter(proc.stdout.readline, b""):
                self._keep(line)
        except (OSError, ValueError):
            pass

    def stop(self) -> None:
        """Stop the process (SIGTERM, then SIGKILL after 5 s)."""
        if self._proc is None:
            return
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(5.0)
        if self._drainer is not None:
            self._drainer.join(2.0)  # its last line: how far it flew and how long it waited
        if self._proc.stdout is not None:
            self._proc.stdout.close()
        self._proc = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def pacing_note(self) -> str | None:
        """After :meth:`stop`: the vehicle seconds flown, the effective speedup and the wall
        seconds the SITL waited for the ground station, from its last line (None if absent)."""
        found = _STOPPED.search(self.last_line)
        if found is None:
            return None
        vehicle_s, wall_s, held = float(found[1]), float(found[2]), found[3]
        text = f"built-in SITL: {vehicle_s:.0f} s of flight in {wall_s:.0f} s"
        if wall_s > 0:
            text += f" ({vehicle_s / wall_s:.1f}x real time"
            text += f", {float(held):.0f} s of it waiting for this ground station)" if held else ")"
        return text

    def __enter__(self) -> BuiltinSitl:
        return self.start()

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


class ReadReporter:
    """A connection listener that tells the built-in SITL how far the telemetry has been read.

    Every :data:`READ_REPORT_EVERY_S` vehicle seconds of the vehicle's telemetry taken off the
    socket, it sends NAMED_VALUE_INT ``GT_READ`` with ``time_boot_ms`` the newest vehicle time
    read. A station that stops reading (stalled, or busy identifying) stops reporting, and the
    SITL holds its clock :data:`READ_LEAD_S` ahead of the last report.
    """

    def __init__(self, conn: Connection, every_s: float = READ_REPORT_EVERY_S) -> None:
        self.conn, self.every_s = conn, every_s
        self.newest_ms = -1
        self._reported_ms = -1
        self.sent = self.failed = 0

    def __call__(self, msg: Any) -> None:
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is None or msg.get_srcSystem() != self.conn.target_system:
            return
        self.newest_ms = max(self.newest_ms, int(t_ms))
        if self.newest_ms - self._reported_ms < self.every_s * 1000.0:
            return
        self._reported_ms = self.newest_ms
        try:
            self.conn.send(self.conn.mav.named_value_int_encode(
                self.newest_ms & 0xFFFFFFFF, READ_REPORT_NAME.encode("ascii"), 0))
            self.sent += 1
        except LinkError:  # counted; the SITL runs free after a while without reports
            self.failed += 1
