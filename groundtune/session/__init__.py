"""The live tuning session around the pure core: what an operator runs against a vehicle.

Modules in data-flow order:

- ``scenario``      the one TOML scenario loader (rejects unknown keys; ``[sitl]`` is kept as
                    data and checked where the simulator runs), its keys, defaults and
                    ranges in ``scenario_schema``
- ``builtin_sitl``  the built-in SITL started as a separate process (no import of sitl_bridge)
- ``app``           one live run set up (``groundtune tune``): SITL or ``--connect``, link,
                    journal, Rerun sink, the vehicle's gains; then the driver
- ``live_driver``   the live driver: link -> core -> protocol, with its roles
                    ``live_excitation`` (start a maneuver, find its window) and
                    ``live_identify`` (estimates, journal and Rerun, the live poles)
- ``autopilot_link`` ArduPilot/PX4 modes, stick from the ground station, flight-condition checks
- ``link_patience`` link operations that survive stalls of the ground station itself
- ``write_guard``   the last guard before any PARAM_SET (scenario gains, bounds, exact restore)
- ``journal``       append-only JSONL session journal; resume and replay
- ``history``       what a journal says: the rebuilt machine's maneuvers, windows and roles
- ``summary``       the final report of a session (text and JSON)
- ``csvio``         CSV records for ``groundtune identify``
"""
