"""Start real ArduPlane / PX4 SITL on our physics for the optional real-firmware tier.

Nothing here builds or ships firmware: the user names a binary they built per ArduPilot's or
PX4's own documentation in ``GROUNDTUNE_ARDUPLANE`` / ``GROUNDTUNE_PX4``. This module turns that
into processes:

- **ports**: ArduPlane instance ``-I N`` serves MAVLink on TCP 5760 + 10 N (SERIAL0; 5762/5763
  SERIAL1/2) and sends its JSON servo packets to UDP 9002 + 10 N unless ``--sim-port-out`` says
  otherwise (../shared/notes/ardupilot-sitl.md); so the physics server binds any free UDP port
  (``--port 0``, the port read back from its listening line) and ArduPlane is told it with
  ``--sim-port-out``, and the instance is the first whose SERIAL0-2 TCP ports are free. PX4
  instance ``-i N`` connects to its simulator on TCP 4560 + N and listens for its GCS on UDP
  18570 + N, sending to 127.0.0.1:14550 (../shared/notes/px4-sitl.md): the HIL server binds
  4560 + N of the first instance whose 4560 + N and 18570 + N are free.
- **command lines**: :func:`physics_command`, :func:`arduplane_command`, :func:`px4_command`.
- **processes**: :class:`FirmwareRun` starts the physics server, then the firmware, in a
  temporary folder, logs both to files there and ends both (by their own pid) on exit.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

ARDUPLANE_ENV = "GROUNDTUNE_ARDUPLANE"
PX4_ENV = "GROUNDTUNE_PX4"
ARDUPLANE_DEFAULTS_ENV = "GROUNDTUNE_ARDUPLANE_DEFAULTS"
SKIP_ARDUPLANE = (f"set {ARDUPLANE_ENV} to an arduplane SITL binary built per ArduPilot's docs "
                  "(e.g. ArduPilot/build/sitl/bin/arduplane)")
SKIP_PX4 = (f"set {PX4_ENV} to a PX4 SITL binary or build folder built per PX4's docs "
            "(e.g. PX4-Autopilot/build/px4_sitl_default)")
ARDUPILOT_MAVLINK_BASE = 5760  # SERIAL0 tcp port of instance 0; + 10 per instance
ARDUPILOT_INSTANCE_STRIDE = 10
PX4_SIM_BASE = 4560  # + instance
PX4_GCS_LOCAL_BASE = 18570  # + instance
PX4_GCS_REMOTE = 14550  # where every PX4 instance sends its GCS stream
PX4_SIM_MODEL = "gazebo-classic_plane"  # selects airframe 1030 (plane)
ROOT = Path(__file__).resolve().parents[2]
SHIPPED_PARM = ROOT / "sitl_bridge" / "data" / "arduplane_ultrastick120.parm"
_LISTENING = re.compile(r"listening: (?:udp|tcp)=[^:\s]+:(\d+)")


def tcp_port_free(port: int, host: str = "127.0.0.1") -> bool:
    """Nothing listens on (and nothing holds) TCP ``host:port``."""
    return _bindable(socket.SOCK_STREAM, host, port)


def udp_port_free(port: int, host: str = "127.0.0.1") -> bool:
    """UDP ``host:port`` can be bound."""
    return _bindable(socket.SOCK_DGRAM, host, port)


def _bindable(kind: int, host: str, port: int) -> bool:
    if not 0 < port < 65536:
        return False
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def pick_instance(ports_of: Callable[[int], Sequence[tuple[str, int]]],
                  max_instances: int = 32) -> int:
    """The first instance ``n`` whose ports ``ports_of(n)`` (("tcp"|"udp", port), ...) are free."""
    for n in range(max_instances):
        if all((tcp_port_free if kind == "tcp" else udp_port_free)(port)
               for kind, port in ports_of(n)):
            return n
    raise RuntimeError(f"no free SITL instance among 0-{max_instances - 1}")


def arduplane_ports(n: int, base: int = ARDUPILOT_MAVLINK_BASE) -> tuple[tuple[str, int], ...]:
    """SERIAL0-2 TCP ports of ArduPlane instance ``n``."""
    first = base + ARDUPILOT_INSTANCE_STRIDE * n
    return (("tcp", first), ("tcp", first + 2), ("tcp", first + 3))


def px4_ports(n: int, sim_base: int = PX4_SIM_BASE,
              gcs_base: int = PX4_GCS_LOCAL_BASE) -> tuple[tuple[str, int], ...]:
    """The simulator TCP port and the GCS UDP port of PX4 instance ``n``."""
    return (("tcp", sim_base + n), ("udp", gcs_base + n))


def physics_command(kind: str, scenario: Path, port: int) -> list[str]:
    """``python -m sitl_bridge ardupilot-physics|px4-hil`` on ``port`` (0: any free port)."""
    sub = {"ardupilot": "ardupilot-physics", "px4": "px4-hil"}.get(kind)
    if sub is None:
        raise ValueError(f"physics kind {kind!r}; valid: ardupilot, px4")
    return [sys.executable, "-m", "sitl_bridge", sub, "--bind", "127.0.0.1", "--port",
            str(port), "--scenario", str(scenario)]


def arduplane_defaults(binary: Path) -> list[Path]:
    """Defaults files: ``$GROUNDTUNE_ARDUPLANE_DEFAULTS`` (comma-separated) if set, else the
    tree's Tools/autotest/models/plane.parm (when the binary sits in build/sitl/bin of an
    ArduPilot tree) followed by our shipped file, which overrides it."""
    given = os.environ.get(ARDUPLANE_DEFAULTS_ENV)
    if given:
        return [Path(p) for p in given.split(",") if p]
    tree = binary.resolve().parents[3] if len(binary.resolve().parents) > 3 else None
    plane = tree / "Tools" / "autotest" / "models" / "plane.parm" if tree else None
    return ([plane] if plane is not None and plane.is_file() else []) + [SHIPPED_PARM]


def arduplane_command(binary: Path, *, instance: int, physics_port: int,
                      defaults: Sequence[Path], home_alt_m: float, speedup: float,
                      home: tuple[float, float] = (-35.363261, 149.165230),
                      heading_deg: float = 0.0) -> list[str]:
    """ArduPlane SITL flying our JSON physics at 127.0.0.1:``physics_port``."""
    return [str(binary), "--model", "JSON:127.0.0.1", "--speedup", f"{speedup:g}",
            "-I", str(instance), "-w", "--sim-port-out", str(physics_port),
            "--home", f"{home[0]},{home[1]},{home_alt_m:g},{heading_deg:g}",
            "--defaults", ",".join(str(p) for p in defaults)]


def px4_paths(given: Path) -> tuple[Path, Path]:
    """(binary, build folder) from ``GROUNDTUNE_PX4``: the px4 binary or its build folder."""
    given = Path(given)
    if given.is_dir():
        return given / "bin" / "px4", given
    return given, given.resolve().parent.parent


def px4_command(given: Path, *, instance: int) -> tuple[list[str], dict[str, str]]:
    """PX4 SITL (posix) instance ``instance`` with the plane airframe and simulator_mavlink:
    the argv (run in a fresh working folder) and the environment additions."""
    binary, build = px4_paths(given)
    env = {"PX4_SIM_MODEL": PX4_SIM_MODEL}
    return [str(binary), "-i", str(instance), "-d", str(build / "etc")], env


def read_listening_port(lines: Sequence[str]) -> int | None:
    """The port of a physics server's ``... listening: udp=HOST:PORT`` line, if printed."""
    for line in lines:
        m = _LISTENING.search(line)
        if m:
            return int(m.group(1))
    return None


@dataclass
class FirmwareRun:
    """The physics server and the firmware as two child processes in ``workdir``."""

    workdir: Path
    procs: list[tuple[str, subprocess.Popen[bytes], IO[Any]]] = field(default_factory=list)

    def start(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None,
              cwd: Path | None = None) -> subprocess.Popen[bytes]:
        """Start one process, its output in ``workdir/name.log``."""
        log = open(self.workdir / f"{name}.log", "wb")  # noqa: SIM115  (closed in stop)
        proc = subprocess.Popen(list(argv), cwd=cwd or self.workdir, stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, **(env or {})})
        self.procs.append((name, proc, log))
        return proc

    def log_text(self, name: str) -> str:
        """What the process ``name`` printed so far."""
        path = self.workdir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def wait_listening(self, name: str, timeout_s: float = 90.0) -> int:
        """The port a physics server says it listens on (RuntimeError with its log if not)."""
        end = time.monotonic() + timeout_s
        proc = next(p for n, p, _ in self.procs if n == name)
        while time.monotonic() < end:
            port = read_listening_port(self.log_text(name).splitlines())
            if port is not None:
                return port
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        raise RuntimeError(f"{name} did not report a listening port:\n{self.log_text(name)}")

    def stop(self) -> None:
        """End every process started here (SIGTERM, then SIGKILL after 10 s), last first."""
        for _name, proc, log in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(10.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5.0)
            log.close()
        self.procs.clear()

    def __enter__(self) -> FirmwareRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ThrottleHolder:
    """Holds one RC channel (default RC3, at the cruise throttle) by RC_CHANNELS_OVERRIDE
    from the GCS system id on ArduPlane's SERIAL1 (5 Hz wall, well inside RC_OVERRIDE_TIME;
    65535 leaves every other channel, the session's pitch stick included, untouched)."""

    def __init__(self, url: str, pwm: int, channel: int = 3) -> None:
        from pymavlink import mavutil

        if not 1 <= channel <= 8:
            raise ValueError(f"channel {channel!r}; valid: 1-8")
        self.mav = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.pwm, self.channel, self._stop = pwm, channel, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        channels = [65535] * 8
        channels[self.channel - 1] = self.pwm
        while not self._stop.wait(0.2):
            self.mav.mav.heartbeat_send(6, 8, 0, 0, 0)
            self.mav.mav.rc_channels_override_send(1, 1, *channels)

    def __enter__(self) -> ThrottleHolder:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.mav.close()
