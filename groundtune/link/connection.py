"""A MAVLink 2 connection to one vehicle: pymavlink transport, heartbeat, discovery, link loss,
signing, and a tlog of everything that passes.

``Connection(url)`` accepts pymavlink connection strings: ``udpin:HOST:PORT`` (listen),
``udpout:HOST:PORT`` (send first), ``tcp:HOST:PORT``, or a serial device (``/dev/ttyUSB0`` with
``baud``). The connection is single-threaded: everything happens inside :meth:`Connection.recv`
/ :meth:`Connection.pump`, which the caller runs at least once a second (the ground heartbeat
and the tlog flush are serviced there). Every received message goes to the listeners added with
:meth:`Connection.add_listener` (telemetry buffers, the parameter client), in arrival order.

Signing: a key file (32 raw bytes, 64 hex characters, or a passphrase whose SHA-256 is the key,
as MAVProxy and the SITL read it) that must not be readable by group or others.
"""

from __future__ import annotations

import contextlib
import io
import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from groundtune.errors import LinkError, LinkLost, NoVehicle, ScenarioError
from groundtune.link._mav import mavlink, mavutil
from groundtune.link.tlog import TlogWriter
from groundtune.signing_key import load_signing_key

__all__ = ["Connection", "VehicleInfo", "load_signing_key", "default_tlog_path"]

Listener = Callable[[Any], None]

_NOT_VEHICLES = {mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                 mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_TYPE_ADSB}


@dataclass(frozen=True)
class VehicleInfo:
    """The vehicle found by :meth:`Connection.wait_vehicle` (from its HEARTBEAT)."""

    system_id: int
    component_id: int
    mav_type: int
    autopilot: int


def default_tlog_path(directory: str | Path = ".") -> Path:
    """``groundtune-YYYYmmdd-HHMMSS.tlog`` in ``directory``."""
    return Path(directory) / time.strftime("groundtune-%Y%m%d-%H%M%S.tlog")


RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024  # ~8 s of all streams at 50 Hz: rides out a busy moment


def _enlarge_receive_buffer(master: Any) -> None:
    """Ask for a large UDP receive buffer so that telemetry survives a busy ground station
    (the kernel caps it at net.core.rmem_max); other link kinds are left alone."""
    sock = getattr(master, "port", None)
    if not isinstance(sock, socket.socket) or sock.type != socket.SOCK_DGRAM:
        return
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError:
        pass


_DRAIN_BEFORE_LOSS_S = 2.0  # wall seconds of waiting telemetry read before a silence is judged
_TCP_RETRIES = 3  # pymavlink's own retry loop, 1 s apart


def _open(url: str, baud: int, source_system: int, source_component: int) -> Any:
    """The pymavlink connection, or one :class:`NoVehicle` error saying why it cannot open.

    pymavlink prints each failed TCP attempt (``[Errno 111] Connection refused sleeping``) on
    stdout before giving up; those lines are kept and summarised in the error instead.
    """
    chatter = io.StringIO()
    try:
        with contextlib.redirect_stdout(chatter):
            return mavutil.mavlink_connection(
                url, baud=baud, source_system=source_system, source_component=source_component,
                dialect="ardupilotmega", autoreconnect=True, retries=_TCP_RETRIES,
            )
    except (OSError, ValueError) as err:
        tries = 1 + chatter.getvalue().count("sleeping")
        hint = ""
        if isinstance(err, ConnectionRefusedError):
            hint = "; nothing accepts connections there: is the vehicle (or MAVProxy) running?"
        elif isinstance(err, FileNotFoundError):
            hint = "; no such device (serial links: /dev/ttyUSB0, /dev/ttyACM0, ...)"
        raise NoVehicle(f"cannot open MAVLink connection {url!r}: {err}"
                        + (f" ({tries} attempts)" if tries > 1 else "") + hint) from err


class Connection:
    """One MAVLink link to a vehicle (see the module doc).

    Parameters
    ----------
    url : pymavlink connection string.
    baud : serial baud rate.
    source_system, source_component : our ids (255/190: a ground station).
    tlog : file to record to (None: no recording).
    signing_key : key file path (see :func:`load_signing_key`); None: no signing.
    heartbeat_period_s : period of our HEARTBEAT [s].
    link_timeout_s : vehicle silence taken as link loss [s]: no message of the vehicle (a
        heartbeat, or any other once its heartbeat has made it the target) for this long.
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int = 57600,
        source_system: int = 255,
        source_component: int = 190,
        tlog: str | Path | None = None,
        signing_key: str | Path | None = None,
        heartbeat_period_s: float = 1.0,
        link_timeout_s: float = 3.0,
    ) -> None:
        self.url = url
        self.master = _open(url, baud, source_system, source_component)
        self.master.mav.robust_parsing = True
        _enlarge_receive_buffer(self.master)
        self.mav: Any = self.master.mav  # encoder: conn.mav.<message>_send(...)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self.master.mav.set_send_callback(self._on_send)
        self._listeners: list[Listener] = []
        self.vehicle: VehicleInfo | None = None
        self.heartbeat_period_s, self.link_timeout_s = heartbeat_period_s, link_timeout_s
        self._last_hb_out = -float("inf")
        self._last_hb_in: float | None = None
        self.bad_data = 0
        self.received = 0
        if signing_key is not None:
            self._setup_signing(load_signing_key(signing_key))

    # -- setup ---------------------------------------------------------------------------------

    def _setup_signing(self, key: bytes) -> None:
        allowed = {mavlink.MAVLINK_MSG_ID_RADIO_STATUS}

        def accept_unsigned(_mav: Any, msg_id: int) -> bool:
            return msg_id in allowed

        self.master.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=accept_unsigned)

    @property
    def signing_rejects(self) -> int:
        """Packets dropped for a missing or bad signature."""
        return int(self.master.mav.signing.reject_count)

    def add_listener(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def remove_listener(self, fn: Listener) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    @property
    def target_system(self) -> int:
        return self.vehicle.system_id if self.vehicle is not None else 1

    @property
    def target_component(self) -> int:
        return self.vehicle.component_id if self.vehicle is not None else 1

    # -- I/O -----------------------------------------------------------------------------------

    def _on_send(self, msg: Any, *_: Any) -> None:
        if self.tlog is not None:
            self.tlog.write_message(msg)

    def send(self, msg: Any) -> None:
        """Send a message object (``conn.mav.<name>_encode(...)``)."""
        try:
            self.master.mav.send(msg)
        except OSError as err:
            raise LinkError(f"send on {self.url!r} failed: {err}") from err

    def _service(self) -> None:
        now = time.monotonic()
        if now - self._last_hb_out >= self.heartbeat_period_s:
            self._last_hb_out = now
            try:
                self.master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                               0, 0, mavlink.MAV_STATE_ACTIVE)
            except OSError:
                pass  # udpin before the vehicle spoke: nobody to send to yet
        if self.tlog is not None:
            self.tlog.tick()

    def recv(self, timeout_s: float = 0.0) -> Any | None:
        """The next message (None if none within ``timeout_s``); listeners see it first."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._service()
            msg = self.master.recv_msg()
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._deliver(msg)
                return msg
            self.bad_data += msg is not None
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            if msg is None:
                self.master.select(min(left, 0.05))

    def _deliver(self, msg: Any) -> None:
        self.received += 1
        if self.tlog is not None:
            self.tlog.write_message(msg)
        if msg.get_type() == "HEARTBEAT" and self._is_vehicle(msg):
            self._last_hb_in = time.monotonic()
            if self.vehicle is None:
                self.vehicle = VehicleInfo(msg.get_srcSystem(), msg.get_srcComponent(),
                                           msg.type, msg.autopilot)
        elif self.vehicle is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (
                self.vehicle.system_id, self.vehicle.component_id):
            self._last_hb_in = time.monotonic()  # heard: on a lossy radio, any message counts
        for fn in list(self._listeners):
            fn(msg)

    def _is_vehicle(self, msg: Any) -> bool:
        if msg.type in _NOT_VEHICLES or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        v = self.vehicle
        return v is None or (msg.get_srcSystem(), msg.get_srcComponent()) == (
            v.system_id, v.component_id)

    def pump(self, duration_s: float) -> int:
        """Receive for ``duration_s`` [s]; returns the number of messages."""
        end = time.monotonic() + duration_s
        count = 0
        while (left := end - time.monotonic()) > 0:
            if self.recv(left) is not None:
                count += 1
        return count

    def wait_vehicle(self, timeout_s: float = 10.0, system_id: int | None = None) -> VehicleInfo:
        """Wait for a vehicle HEARTBEAT (of ``system_id`` if given) and make it the target."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.recv(min(0.1, max(0.0, end - time.monotonic())))
            v = self.vehicle
            if v is not None and (system_id is None or v.system_id == system_id):
                return v
            if v is not None:
                self.vehicle = None  # another system: keep looking
        raise NoVehicle(f"no vehicle heartbeat on {self.url!r} within {timeout_s:g} s"
                       + (f" (looking for system {system_id})" if system_id is not None else ""))

    # -- link health ---------------------------------------------------------------------------

    @property
    def heartbeat_age_s(self) -> float | None:
        """Seconds since the vehicle was last heard (None before its first heartbeat)."""
        return None if self._last_hb_in is None else time.monotonic() - self._last_hb_in

    @property
    def link_ok(self) -> bool:
        age = self.heartbeat_age_s
        return age is not None and age <= self.link_timeout_s

    def check_link(self) -> None:
        """Raise :class:`LinkLost` if the vehicle has been silent for ``link_timeout_s``.

        A ground station that was itself stalled (a loaded machine) finds the vehicle's
        heartbeats waiting in its receive buffer: what is waiting is read (for at most
        ``_DRAIN_BEFORE_LOSS_S`` wall seconds) before the silence is judged.
        """
        if self.link_ok:
            return
        end = time.monotonic() + _DRAIN_BEFORE_LOSS_S
        while not self.link_ok and time.monotonic() < end and self.recv(0.0) is not None:
            pass
        age = self.heartbeat_age_s
        if age is None or age > self.link_timeout_s:
            what = "never heard" if age is None else f"silent for {age:.1f} s"
            raise LinkLost(f"vehicle on {self.url!r} {what} (link timeout "
                           f"{self.link_timeout_s:g} s)")

    # -- commands ------------------------------------------------------------------------------

    def request_streams(self, rates_hz: Mapping[str, float]) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for each message name -> rate [Hz] (fire and forget)."""
        for name, rate in rates_hz.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None:
                raise ScenarioError(f"unknown MAVLink message {name!r} in stream request")
            interval_us = int(1e6 / rate) if rate > 0 else -1
            self.mav.command_long_send(self.target_system, self.target_component,
                                       mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                       interval_us, 0, 0, 0, 0, 0)

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
        try:
            self.master.close()
        except OSError:
            pass

    def __enter__(self) -> Connection:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

