"""All MAVLink knowledge: the only code that touches MAVLink sockets and files, and the
vehicle profiles that say which message field carries which signal.

- ``connection``  pymavlink connections (udp/tcp/serial), heartbeat, link loss, signing
- ``params_io``   verified parameter reads and writes (drives protocol.params with the clock)
- ``profiles``    vehicle profile loader (groundtune/profiles/*.toml)
- ``signal_map``  profile signal mapping: message.field, scale/offset, PWM calibration -> SI
- ``telemetry``   MAVLink messages -> named signal samples by vehicle profile, vehicle time
- ``tlog``        record and replay standard .tlog files
"""
