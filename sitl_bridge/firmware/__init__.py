"""External-physics servers: real autopilot firmware flying the nonlinear Ultra Stick 120.

- :mod:`sitl_bridge.firmware.airframe_driver` — the shared pure core: the airframe advanced by a
  fixed physics step from surface commands through the project's actuator model, with optional
  sensor noise and Dryden turbulence, producing the state both protocols need.
- :mod:`sitl_bridge.firmware.ardupilot_json` / :mod:`~sitl_bridge.firmware.ardupilot_server` —
  ArduPilot's SITL JSON interface (UDP, servo packets in, one JSON state line out, lock-step);
  ``python -m sitl_bridge ardupilot-physics``.
- :mod:`sitl_bridge.firmware.px4_hil` / :mod:`~sitl_bridge.firmware.px4_server` — PX4's
  ``simulator_mavlink`` HIL interface (TCP 4560, HIL_ACTUATOR_CONTROLS in, HIL_SENSOR/HIL_GPS
  out, lock-step on time_usec); ``python -m sitl_bridge px4-hil``.

The repository carries no autopilot code: the firmware is met only through these documented
interfaces (see docs/own-aircraft.md for the command lines).
"""
