"""``python -m sitl_bridge ardupilot-physics``: the Ultra Stick 120 as ArduPlane's physics (JSON).

Command lines (ArduPlane SITL built by the user per ArduPilot's documentation; this repository
carries no ArduPilot code)::

    python -m sitl_bridge ardupilot-physics --scenario scenarios/paper_baseline.toml
    arduplane --model JSON:127.0.0.1 --speedup 1 -I0 -w --home -35.363261,149.165230,304.8,0 \\
        --defaults Tools/autotest/models/plane.parm,$(python -m sitl_bridge ardupilot-physics \\
        --print-defaults)
    groundtune tune --connect tcp:127.0.0.1:5760 ...

The server binds UDP 127.0.0.1:9002 (``--port``; ArduPilot sends to 9002 + 10 × instance, or to
``--sim-port-out``) and answers every servo packet, to the address it came from, with one JSON
state line (:mod:`sitl_bridge.firmware.ardupilot_json`). Lock-step: physics time advances one
step (``--rate``, default 400 Hz: 2.5 ms) per new frame and never otherwise, so ArduPilot's clock
is the physics clock; ``--speedup`` on the ArduPlane side is then only a ceiling. Repeated
frames are answered without a step, a lower frame_count (the firmware restarted) resets the
physics, gaps are counted and reported. ``--home``'s altitude should be the flight condition's
altitude so that ArduPilot's simulated baro and pitot see the model's air density.

At start it prints the firmware parameters it expects (from the shipped defaults file
``sitl_bridge/data/arduplane_ultrastick120.parm``: ARSPD_SKIP_CAL 1 and ARSPD_OFFSET 2013 for the
airspeed calibration trap, SCHED_LOOP_RATE 100 ≥ 63 for 50-Hz streams, SERVOn_FUNCTION
aileron 4 / elevator 19 / throttle 70 / rudder 21); the servo mapping is read from that same file
(or ``--defaults``). On SIGINT/SIGTERM it prints its counters as JSON and exits with status 0.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import socket
import threading
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from sitl_bridge.firmware.airframe_driver import AirframeDriver, DriverOptions, project_noise
from sitl_bridge.firmware.ardupilot_json import ArduPilotSession, ServoMap, parse_parm
from sitl_bridge.firmware.options import ARDUPILOT_PORT, sim_config_from_args

__all__ = ["ArduPilotPhysicsServer", "run", "default_parm_path", "load_parm",
           "expected_parameters", "DEFAULT_PORT"]

DEFAULT_PORT = ARDUPILOT_PORT
PARM_NAME = "arduplane_ultrastick120.parm"
_EXPECTED_PREFIXES = ("ARSPD_", "SIM_ARSPD_OFS", "SCHED_LOOP_RATE", "SIM_RATE_HZ",
                      "TRIM_THROTTLE")


def default_parm_path() -> Path:
    """Where the shipped ArduPlane defaults file is installed."""
    return Path(str(resources.files("sitl_bridge") / "data" / PARM_NAME))


def load_parm(paths: str | None) -> tuple[dict[str, float], list[Path]]:
    """Parameters of comma-separated ``.parm`` files, later files overriding (default: ours)."""
    files = [Path(p) for p in paths.split(",")] if paths else [default_parm_path()]
    params: dict[str, float] = {}
    for f in files:
        params.update(parse_parm(f.read_text(encoding="utf-8"), str(f)))
    return params, files


def expected_parameters(params: dict[str, float]) -> list[str]:
    """The lines ``NAME VALUE`` the firmware must run with (air data, rates, servo functions)."""
    keys = [k for k in params if k.startswith(_EXPECTED_PREFIXES) or k.endswith("_FUNCTION")]
    return [f"{k} {params[k]:g}" for k in keys]


class ArduPilotPhysicsServer:
    """The UDP endpoint around one :class:`ArduPilotSession`.

    Parameters
    ----------
    session : protocol state and airframe. host, port : bind address (port 0: any free port).
    log : where status lines go (default: stdout, flushed).
    """

    def __init__(self, session: ArduPilotSession, host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, log: Callable[[str], None] | None = None) -> None:
        self.session = session
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))  # blocking: one system call per packet (see wake)
        self.log = log or (lambda line: print(line, flush=True))
        self.peer: tuple[str, int] | None = None
        self._last_gap_report = -math.inf
        self._departures = 0

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def serve(self, stop: threading.Event) -> None:
        """Answer packets until ``stop`` is set (then :meth:`wake` the blocked receive)."""
        sock, handle, drv = self.sock, self.session.handle, self.session.driver
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except OSError:
                if stop.is_set():
                    break
                raise
            if stop.is_set():
                break
            reply, kind = handle(data)
            if kind != "new" or addr != self.peer or drv.departures != self._departures:
                self._report(kind, addr)  # rare: report before answering
            if reply is not None:
                sock.sendto(reply, addr)

    def _report(self, kind: str, addr: tuple[str, int]) -> None:
        s = self.session
        if addr != self.peer and kind != "bad":
            self.peer = addr
            layouts = "32" if s.layouts.get(29569) else "16"
            self.log(f"firmware connected from {addr[0]}:{addr[1]} ({layouts}-channel packets)")
        d = s.driver
        if d.departures != self._departures:
            self._departures = d.departures
            if d.departures:
                self.log(f"departure {d.departures} from the model's envelope at "
                         f"{d.last_departure}: back to trimmed flight")
        if kind == "restart":
            self.log(f"frame_count went back to {s.tracker.last}: firmware restarted, "
                     "physics reset")
        elif kind == "bad" and s.bad_packets in (1, 10, 100, 1000):
            self.log(f"{s.bad_packets} datagram(s) that are not servo packets ignored")
        now = time.monotonic()
        if kind == "gap" and now - self._last_gap_report > 1.0:
            self.log(f"frame_count gaps: {s.tracker.gaps} ({s.tracker.missed} frames missed)")
            self._last_gap_report = now

    def wake(self) -> None:
        """Unblock :meth:`serve` (after setting its stop event) with an empty datagram."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"", self.address)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


def build_session(args: argparse.Namespace) -> tuple[ArduPilotSession, list[Path],
                                                     dict[str, float]]:
    """The session the parsed options describe, the defaults files and their parameters."""
    cfg = sim_config_from_args(args)
    params, files = load_parm(args.defaults)
    noise = project_noise(cfg.noise_scale) if args.noise else None
    opts = DriverOptions(step_s=1.0 / args.rate, start=args.start,
                         heading_rad=math.radians(args.heading), noise=noise, seed=args.seed)
    session = ArduPilotSession(AirframeDriver(cfg, opts), ServoMap.from_params(params),
                               mechanical_trim=not args.no_mechanical_trim)
    return session, files, params


def run(args: argparse.Namespace) -> int:
    """The subcommand: print what the firmware needs, serve until SIGINT/SIGTERM."""
    if args.print_defaults:
        print(default_parm_path())
        return 0
    session, files, params = build_session(args)
    server = ArduPilotPhysicsServer(session, args.bind, args.port)
    d = session.driver
    host, port = server.address
    print(f"sitl_bridge ardupilot-physics listening: udp={host}:{port} rate={args.rate:g} Hz "
          f"start={args.start} airspeed={d.trim.airspeed_m_s:.3f} m/s "
          f"altitude={d.trim.altitude_m:.1f} m", flush=True)
    print("expected firmware parameters (" + ", ".join(map(str, files)) + "):")
    for line in expected_parameters(params):
        print(f"  {line}")
    port_opt = "" if port == DEFAULT_PORT else f" --sim-port-out {port}"
    print("start ArduPlane with: arduplane --model JSON:127.0.0.1 --speedup 1 -I0 -w"
          f"{port_opt} --home LAT,LON,{d.trim.altitude_m:.1f},{args.heading:g} --defaults "
          f"Tools/autotest/models/plane.parm,{','.join(map(str, files))}", flush=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # both end the blocked receive
    try:
        server.serve(threading.Event())
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        print(json.dumps({"ardupilot_physics": session.stats()}), flush=True)
    return 0
