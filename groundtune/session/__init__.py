"""The live tuning session around the pure core: what an operator runs against a vehicle.

Modules in data-flow order:

- ``scenario``      the one TOML scenario loader (rejects unknown keys)
- ``builtin_sitl``  the built-in SITL started as a separate process (no import of sitl_bridge)
- ``app``           the live driver: link -> core -> protocol (``groundtune tune``)
- ``journal``       append-only JSONL session journal; resume and replay
- ``summary``       the final report of a session (text and JSON)
- ``csvio``         CSV records for ``groundtune identify``
"""
