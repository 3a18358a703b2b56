"""The MAVLink endpoint of the SITL: UDP/TCP transports, telemetry streams, clock, signing.

Start it in-process with :class:`SitlServer` (``start()`` / ``stop()``), or from the command
line with ``python -m sitl_bridge serve`` / ``groundtune sitl`` (:mod:`sitl_bridge.server.cli`).
"""

from __future__ import annotations

from sitl_bridge.server.server import ServerConfig, SitlServer, make_simulation

__all__ = ["ServerConfig", "SitlServer", "make_simulation"]
