"""The only code that touches MAVLink sockets and files.

- ``connection``  pymavlink connections (udp/tcp/serial), heartbeat, link loss, signing
- ``telemetry``   MAVLink messages -> named signal samples by vehicle profile, vehicle time
- ``tlog``        record and replay standard .tlog files
"""
