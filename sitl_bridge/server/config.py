"""ServerConfig: how to run the SITL MAVLink endpoint (addresses, clock, seed, signing, files).

A frozen value with no I/O; :class:`sitl_bridge.server.server.SitlServer` binds its sockets from
it. Importable from :mod:`sitl_bridge.server.server` and :mod:`sitl_bridge.server` too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ServerConfig"]


@dataclass(frozen=True)
class ServerConfig:
    """How to run the endpoint.

    Attributes
    ----------
    udp_target : (host, port) or None
        Where UDP telemetry goes (besides whoever speaks); None disables UDP entirely unless
        ``udp_bind`` is set.
    udp_bind : (host, port)
        Local UDP address (port 0: ephemeral).
    tcp : (host, port) or None
        TCP server address (port 0: ephemeral); None for no TCP.
    speedup : float
        1.0 real time, N× real time, ``math.inf`` lock-step as fast as possible.
    seed : int
        Seed of all noise.
    signing_key : bytes or None
        32-byte MAVLink 2 signing key; None: no signing.
    params_file : Path or None
        Loaded at start if it exists; target of PREFLIGHT_STORAGE.
    rates_hz : dict or None
        Initial stream rates by message id (None: the defaults of telemetry.py).
    reader_lead_s : float or None
        Hold the vehicle clock while it is this many vehicle seconds ahead of the ground
        station's read reports (a simulator's courtesy; a real vehicle does not wait); None:
        never wait (sitl_bridge.server.pacing).
    """

    udp_target: tuple[str, int] | None = ("127.0.0.1", 14550)
    udp_bind: tuple[str, int] = ("127.0.0.1", 0)
    tcp: tuple[str, int] | None = None
    speedup: float = 1.0
    seed: int = 0
    signing_key: bytes | None = None
    params_file: Path | None = None
    rates_hz: dict[int, float] | None = field(default=None, hash=False)
    reader_lead_s: float | None = None
