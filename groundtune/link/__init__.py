"""The only code that touches MAVLink sockets and files.

- ``connection``  pymavlink connections (udp/tcp/serial), heartbeat, link loss, signing
- ``params_io``   verified parameter reads and writes (drives protocol.params with the clock)
- ``profiles``    vehicle profile loader (groundtune/profiles/*.toml)
- ``telemetry``   MAVLink messages -> named signal samples by vehicle profile, vehicle time
- ``tlog``        record and replay standard .tlog files
"""
