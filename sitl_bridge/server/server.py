"""The SITL MAVLink endpoint: sockets, clock and telemetry around a Simulation.

In-process use (e.g. in tests)::

    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=math.inf))
    server.start()          # background thread; or server.serve_forever() in this thread
    ...
    server.stop()           # thread-safe; closes the sockets

Clock: ``speedup`` 1.0 is real time, N > 0 is N× real time (vehicle time follows the wall clock
scaled by N; if the simulation cannot keep up it runs as fast as it can and does not burst to
catch up), ``math.inf`` is lock-step as fast as possible (the simulation advances in 20 ms
chunks, polls the sockets between chunks, and waits for TCP clients that fall behind).
HEARTBEAT goes out at its vehicle-time rate and at least once per wall-clock second.
With ``reader_lead_s`` the clock (paced or lock-step) also waits for the ground station's read
reports (sitl_bridge.server.pacing; the built-in SITL of ``groundtune tune`` only).

:class:`ServerConfig` is :mod:`sitl_bridge.server.config` (importable from here too); the socket
side of the loop (channels, reading and dispatching input, the ``select`` wait) is the mixin
:class:`sitl_bridge.server.socket_loop.SocketLoop`.
"""

from __future__ import annotations

import math
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

from groundtune.errors import GroundtuneError
from sitl_bridge.params import ParamServer
from sitl_bridge.server.config import ServerConfig
from sitl_bridge.server.pacing import ReaderPace
from sitl_bridge.server.simulation import make_simulation
from sitl_bridge.server.socket_loop import SocketLoop
from sitl_bridge.server.telemetry import Frame, stream_message
from sitl_bridge.server.transport import Signing, TcpChannel, TcpListener, UdpChannel
from sitl_bridge.server.vehicle import Vehicle

__all__ = ["ServerConfig", "SitlServer", "make_simulation"]

LOCKSTEP_CHUNK_US = 20_000
MAX_LAG_S = 0.25  # wall seconds the paced clock may lag before it re-anchors
_MAV_SEVERITY_CRITICAL = 2


class SitlServer(SocketLoop):
    """The MAVLink endpoint of the SITL. Sockets are bound by the constructor.

    Parameters
    ----------
    config : ServerConfig
        Addresses, clock, seed, signing, parameter file.
    sim : Simulation-like, optional
        The plant; :func:`make_simulation` (real Simulation, else stand-in) when None.
    params : ParamServer, optional
        Parameter table; a fresh one when None (SAS gains taken from the simulation, then the
        parameter file applied).
    """

    def __init__(self, config: ServerConfig = ServerConfig(),  # noqa: B008 - frozen value
                 sim: Any = None, params: ParamServer | None = None) -> None:
        self.config = config
        self.sim = sim if sim is not None else make_simulation(seed=config.seed)
        from sitl_bridge.server.vehicles import vehicle_class

        self.autopilot = str(getattr(getattr(self.sim, "config", None), "autopilot", "sas"))
        cls = vehicle_class(self.autopilot)
        self.params = params if params is not None else self._initial_params()
        self.signing = Signing(config.signing_key)
        loop_hz = float(getattr(getattr(self.sim, "config", None), "fcs_rate_hz", 50.0))
        self.scheduler = cls.make_scheduler(config.rates_hz, loop_hz)
        self._vt_us = int(round(self.sim.time_s * 1e6))
        self.vehicle: Vehicle = cls(self.sim, self.params, self.scheduler, lambda: self._vt_us,
                                    config.params_file)
        self.udp: UdpChannel | None = None
        if config.udp_target is not None:
            self.udp = UdpChannel(self.signing, config.udp_bind, config.udp_target)
        self.listener = TcpListener(*config.tcp) if config.tcp is not None else None
        self.pace = ReaderPace(config.reader_lead_s) if config.reader_lead_s is not None else None
        self.tcp_clients: list[TcpChannel] = []
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._boot_unix_s = time.time()
        self._anchor = (time.monotonic(), self._vt_us)  # wall and vehicle time of the paced clock
        self._last_hb_wall = 0.0
        self._busy_s = 0.0
        self._load_permille = 0
        self.wall_elapsed_s = 0.0
        self._link_seq = 1
        self.handler_errors = 0
        self.departed: str | None = None

    def _initial_params(self) -> ParamServer:
        if self.autopilot != "sas":
            from sitl_bridge.server.dialects import personality_params

            return personality_params(self.sim, self.config.params_file)
        params = ParamServer()
        k_alpha, k_q = self.sim.gains
        params.update({"SAS_KALPHA": k_alpha, "SAS_KQ": k_q}, source="simulation gains")
        file = self.config.params_file
        if file is not None and Path(file).exists():
            params.load(file)
        return params

    # --- public ------------------------------------------------------------------------------
    @property
    def udp_address(self) -> tuple[str, int] | None:
        """Local UDP (host, port), or None."""
        return self.udp.address if self.udp is not None else None

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        """Local TCP listening (host, port), or None."""
        return self.listener.address if self.listener is not None else None

    @property
    def vehicle_time_s(self) -> float:
        """Vehicle time [s]."""
        return self._vt_us / 1e6

    def listening_line(self) -> str:
        """One line saying where the endpoint listens (printed by the CLI)."""
        parts = ["sitl_bridge listening:"]
        if self.udp is not None:
            host, port = self.udp.address
            tgt = self.udp.target
            parts.append(f"udp={host}:{port}" + (f" target={tgt[0]}:{tgt[1]}" if tgt else ""))
        if self.listener is not None:
            host, port = self.listener.address
            parts.append(f"tcp={host}:{port}")
        speed = "lockstep" if math.isinf(self.config.speedup) else f"{self.config.speedup:g}x"
        parts += [f"speedup={speed}", f"seed={self.config.seed}",
                  f"signing={'on' if self.signing.key else 'off'}",
                  f"sim={type(self.sim).__module__}.{type(self.sim).__name__}",
                  f"autopilot={self.autopilot}"]
        if self.pace is not None:
            parts.append(f"wait_for_reader={self.pace.lead_us / 1e6:g}s")
        return " ".join(parts)

    def counters(self) -> dict[str, int]:
        """Counters: parse errors, signing rejects, refused PARAM_SETs, dropped messages, ..."""
        out = dict(self.vehicle.counters)
        out["signing_rejects"] = self.signing.rejected
        chans = self._channels()
        peers = [c.peer for c in self.tcp_clients]
        out["parse_errors"] = (self.udp.parse_errors() if self.udp else 0) + sum(
            p.parse_errors for p in peers)
        out["tx_dropped"] = sum(c.dropped for c in chans)
        out["tx_sent"] = sum(c.sent for c in chans)
        out["handler_errors"] = self.handler_errors
        return out

    def start(self) -> threading.Thread:
        """Serve in a daemon thread; returns it."""
        self._thread = threading.Thread(target=self.serve_forever, name="sitl-server",
                                        daemon=True)
        self._thread.start()
        return self._thread

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the loop to stop (thread- and signal-safe) and wait for the thread if any."""
        self._stop.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def __enter__(self) -> SitlServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.close()

    def close(self) -> None:
        """Close all sockets (after the loop ended)."""
        for closable in (self.udp, self.listener, *self.tcp_clients):
            if closable is not None:
                closable.close()
        self._wake_r.close()
        self._wake_w.close()

    def serve_forever(self) -> None:
        """Run until :meth:`stop`. Sockets stay open (call :meth:`close`)."""
        wall0 = time.monotonic()
        self._anchor = (wall0, self._vt_us)
        self._anchor_boot_time()
        while not self._stop.is_set():
            turn0 = time.monotonic()
            self._read_input()
            if math.isinf(self.config.speedup):
                timeout = self._turn_lockstep()
            else:
                timeout = self._turn_paced()
            self._flush_misc()
            self._account(turn0)
            self._wait(timeout)
        self.wall_elapsed_s = time.monotonic() - wall0

    def _held(self) -> bool:
        """The ground station's read reports hold the clock (``reader_lead_s``)."""
        return self.pace is not None and self.pace.held(self._vt_us)

    def _reader_limit(self, target_us: int) -> int:
        limit = self.pace.limit_us() if self.pace is not None else None
        return target_us if limit is None else min(target_us, max(self._vt_us, limit))

    def _turn_lockstep(self) -> float:
        """One 20-ms chunk unless a TCP client or the reader is behind; the select timeout."""
        waiting = any(c.backlogged() for c in self.tcp_clients) or self._held()
        if not waiting:
            self._advance_to(self._reader_limit(self._vt_us + LOCKSTEP_CHUNK_US))
        return 0.05 if waiting else 0.0

    def _turn_paced(self) -> float:
        """Advance to the wall clock's vehicle time (at most MAX_LAG_S at once, never past the
        reader's limit); the select timeout."""
        anchor_wall, anchor_vt = self._anchor
        target = anchor_vt + int((time.monotonic() - anchor_wall) * self.config.speedup * 1e6)
        self._advance_to(self._reader_limit(min(target, self._vt_us + int(MAX_LAG_S * 1e6))))
        if target - self._vt_us > MAX_LAG_S * 1e6:  # cannot keep up (or held): re-anchor
            self._anchor = (time.monotonic(), self._vt_us)
            self._anchor_boot_time()
        if self._held():
            return 0.05  # a read report (input) wakes the loop sooner
        due = self.scheduler.next_due_us()
        return min(0.05, max(0.0, (due - target) / 1e6 / self.config.speedup))

    def _anchor_boot_time(self) -> None:
        """SYSTEM_TIME's boot wall time: the vehicle clock's position now maps to the wall clock
        now (at the start, and again when the clock was re-anchored after falling behind), so
        that boot + vehicle time / speedup is when a message was sent."""
        if math.isfinite(self.config.speedup):
            self._boot_unix_s = time.time() - self._vt_us / 1e6 / self.config.speedup

    # --- loop pieces -------------------------------------------------------------------------
    def _advance_to(self, target_us: int) -> None:
        while True:
            due = self.scheduler.next_due_us()
            if due > target_us:
                break
            self._step_sim_to(due)
            self._emit(self.scheduler.pop_due(due))
        self._step_sim_to(target_us)

    def _step_sim_to(self, t_us: int) -> None:
        if t_us > self._vt_us:
            if self.departed is None:
                try:
                    self.sim.advance((t_us - self._vt_us) / 1e6)
                except GroundtuneError as err:  # sitl_bridge.sim.VehicleDeparted: physics over
                    self._on_departure(err)
            self._vt_us = t_us
            self.vehicle.poll(t_us, self._broadcast)

    def _on_departure(self, err: GroundtuneError) -> None:
        """The airframe left its envelope: say so once and hold it (the clock, heartbeats and
        the parameter protocol go on, so a ground station can see it and restore its gains)."""
        self.departed = str(err)
        print(f"sitl_bridge: {err}", file=sys.stderr, flush=True)
        self._broadcast(self.vehicle.statustext(_MAV_SEVERITY_CRITICAL,
                                                "VEHICLE DEPARTED: simulation held"))

    def _frame(self) -> Frame:
        return Frame(now_s=self._vt_us / 1e6, params=self.params, exc_id=self.vehicle.exc_running,
                     boot_unix_s=self._boot_unix_s, counters=self.counters(),
                     load_permille=self._load_permille)

    def _emit(self, msg_ids: list[int]) -> None:
        if not msg_ids:
            return
        sample = self.sim.sensors()
        frame = self._frame() if 1 in msg_ids else Frame(
            self._vt_us / 1e6, self.params, self.vehicle.exc_running, self._boot_unix_s, {}, 0)
        chans = self._channels()
        for msg_id in msg_ids:
            values = self.vehicle.encode(msg_id, sample, frame)
            for chan in chans:
                chan.send_values(msg_id, values)
            if msg_id == 0:
                self._last_hb_wall = time.monotonic()

    def _flush_misc(self) -> None:
        if time.monotonic() - self._last_hb_wall > 1.0:
            self._broadcast(self.vehicle.heartbeat())
            self._last_hb_wall = time.monotonic()
        self._send_param_lists()
        while self.vehicle.one_shot:
            msg_id, reply = self.vehicle.one_shot.pop(0)
            values = self.vehicle.encode(msg_id, self.sim.sensors(), self._frame())
            reply(stream_message(msg_id, values))
        for client in self.tcp_clients:
            client.flush()
        self.tcp_clients = [c for c in self.tcp_clients if not c.closed]

    def _send_param_lists(self) -> None:
        if not self.vehicle.pending_lists:
            return
        chans = {id(c): c for c in self._channels()}
        for key in self.vehicle.pending_lists:
            chan = chans.get(key)
            for index in range(self.params.count if chan is not None else 0):
                chan.send(self.vehicle.param_value(index))  # type: ignore[union-attr]
        self.vehicle.pending_lists.clear()

    def _account(self, turn0: float) -> None:
        busy = time.monotonic() - turn0
        self._busy_s = 0.98 * self._busy_s + 0.02 * busy
        self._load_permille = int(1000 * min(1.0, self._busy_s / 0.02))
