"""``python -m sitl_bridge px4-hil``: the Ultra Stick 120 as PX4 SITL's simulator (HIL, TCP 4560).

Command lines (PX4 SITL built by the user per PX4's documentation; this repository carries no
PX4 code)::

    python -m sitl_bridge px4-hil --scenario scenarios/paper_baseline.toml
    # in the PX4 tree, with the posix SITL build and the gazebo-classic plane airframe (1030),
    # but no Gazebo: simulator_mavlink then connects to us on TCP 4560
    PX4_SIM_MODEL=gazebo-classic_plane ./build/px4_sitl_default/bin/px4
    groundtune tune --connect udpin:127.0.0.1:14550 ...

PX4 is the TCP client: the server listens on 127.0.0.1:4560 (``--port``; PX4 connects to
4560 + instance) and serves one connection at a time; when PX4 disconnects (or restarts) the
physics resets and the server waits for the next connection. Per connection
(:mod:`sitl_bridge.firmware.px4_hil`): HEARTBEAT, then HIL_SENSOR every physics step (default
250 Hz: 4 ms) and HIL_GPS at 10 Hz, in lock-step on time_usec — each HIL_ACTUATOR_CONTROLS
answering the pending time_usec steps the physics once; until PX4's first answer the server
steps on its own at ``--boot-speedup`` × real time (PX4 boots on these first sensor samples).
Sensor noise is always on (the scenario's, with PX4's minimum where it is smaller: PX4 drops
a sensor that repeats 100 identical values).

Reaching the test condition: PX4 arms only at rest, so the default ``--start ground`` holds
the airplane on a runway at the flight condition's altitude until PX4 arms (HIL_ACTUATOR_CONTROLS
mode & 128), then runs a kinematic takeoff run (4 m/s² along the heading) to the trim airspeed
and releases it, trimmed, into free flight (see :mod:`sitl_bridge.firmware.airframe_driver`).
``--start air`` starts in flight (PX4 then refuses GPS while disarmed: for protocol tests).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import socket
import threading
from collections.abc import Callable

from sitl_bridge.firmware.airframe_driver import (
    PX4_MIN_NOISE,
    AirframeDriver,
    DriverOptions,
    project_noise,
)
from sitl_bridge.firmware.options import PX4_PORT, sim_config_from_args
from sitl_bridge.firmware.px4_hil import MavlinkStreamDecoder, Px4HilSession

__all__ = ["Px4HilServer", "run", "session_factory", "DEFAULT_PORT"]

DEFAULT_PORT = PX4_PORT


class Px4HilServer:
    """TCP listener serving PX4 connections one after another, each a fresh session.

    Parameters
    ----------
    make_session : builds the session of a new connection (fresh physics).
    host, port : listen address (port 0: any free port). boot_speedup : pace of the steps taken
        before PX4's first answer (× real time). log : status lines (default stdout, flushed).
    """

    def __init__(self, make_session: Callable[[], Px4HilSession], host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, boot_speedup: float = 1.0,
                 log: Callable[[str], None] | None = None) -> None:
        self.make_session = make_session
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((host, port))
        self.listener.listen(1)
        self.listener.settimeout(0.2)
        self.boot_speedup = boot_speedup
        self.log = log or (lambda line: print(line, flush=True))
        self.connections = 0
        self.session: Px4HilSession | None = None
        self.finished: list[dict[str, int | float]] = []

    @property
    def address(self) -> tuple[str, int]:
        """The listening (host, port)."""
        host, port = self.listener.getsockname()[:2]
        return str(host), int(port)

    def serve(self, stop: threading.Event) -> None:
        """Accept and serve connections until ``stop`` is set."""
        while not stop.is_set():
            try:
                conn, addr = self.listener.accept()
            except TimeoutError:
                continue
            except OSError:
                if stop.is_set():
                    break
                raise
            self.connections += 1
            self.log(f"firmware connected from {addr[0]}:{addr[1]} (connection "
                     f"{self.connections}): physics reset")
            try:
                self._serve_connection(conn, stop)
            finally:
                conn.close()
                if self.session is not None:
                    self.finished.append(self.session.stats())
                    self.log(f"firmware disconnected after {self.session.steps} steps "
                             f"({self.session.driver.time_s:.3f} s of physics time)")

    def _serve_connection(self, conn: socket.socket, stop: threading.Event) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        session = self.session = self.make_session()
        decoder = MavlinkStreamDecoder()
        boot_timeout = session.driver.options.step_s / self.boot_speedup
        conn.sendall(session.start())
        timeout = boot_timeout
        conn.settimeout(timeout)
        departures = 0
        while not stop.is_set():
            if session.first_answer and timeout != 0.5:  # lock-step: wake only to check stop
                timeout = 0.5
                conn.settimeout(timeout)
            try:
                data = conn.recv(65536)
            except TimeoutError:
                out = session.on_timeout()
                if out is not None:
                    conn.sendall(out)
                continue
            except OSError:
                return
            if not data:
                return
            frames = decoder.feed(data)
            out_parts = [o for mid, pl in frames if (o := session.on_message(mid, pl))]
            if out_parts:
                conn.sendall(b"".join(out_parts))
            if session.driver.departures != departures:
                departures = session.driver.departures
                self.log(f"departure {departures} from the model's envelope at "
                         f"{session.driver.last_departure}: back to trimmed flight")

    def close(self) -> None:
        """Close the listener."""
        self.listener.close()


def session_factory(args: argparse.Namespace) -> Callable[[], Px4HilSession]:
    """A function building a fresh session (driver included) per connection."""
    cfg = sim_config_from_args(args)
    noise = project_noise(cfg.noise_scale).floor(PX4_MIN_NOISE)
    opts = DriverOptions(step_s=1.0 / args.rate, start=args.start,
                         heading_rad=math.radians(args.heading), noise=noise, seed=args.seed)
    driver = AirframeDriver(cfg, opts)

    def make() -> Px4HilSession:
        driver.reset()
        return Px4HilSession(driver, home=args.home, gps_rate_hz=args.gps_rate,
                             mechanical_trim=not args.no_mechanical_trim)
    return make


def run(args: argparse.Namespace) -> int:
    """The subcommand: listen, serve PX4 connections until SIGINT/SIGTERM."""
    make = session_factory(args)
    probe = make()
    server = Px4HilServer(make, args.bind, args.port, args.boot_speedup)
    host, port = server.address
    d = probe.driver
    print(f"sitl_bridge px4-hil listening: tcp={host}:{port} rate={args.rate:g} Hz "
          f"gps={args.gps_rate:g} Hz start={args.start} airspeed={d.trim.airspeed_m_s:.3f} m/s "
          f"altitude={d.trim.altitude_m:.1f} m home={args.home[0]},{args.home[1]}", flush=True)
    print("start PX4 SITL with: PX4_SIM_MODEL=gazebo-classic_plane "
          "./build/px4_sitl_default/bin/px4  (airframe 1030; simulator_mavlink connects to "
          f"tcp {port})", flush=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        server.serve(stop)
    finally:
        server.close()
        print(json.dumps({"px4_hil": server.finished}), flush=True)
    return 0
