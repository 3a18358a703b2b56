"""groundtune: tune flight-control gains in flight by the Learn-to-Fly method.

J. Grauer (NASA), "A Learn-to-Fly Approach for Adaptively Tuning Flight Control Systems":
identify the closed-loop low-order equivalent system from flight data, compute the short-period
metrics with their uncertainty, and take Gauss-Newton steps on the gains until the metrics are
within the threshold of their targets.

Map of the package, in data-flow order::

    MAVLink bytes -> link.connection -> link.telemetry -> core.maneuvers (ShortPeriodRecord)
      -> core.fourier -> core.delay -> core.regression -> core.loes -> core.metrics
      -> core.tuner (core.joint, core.placement) -> core.safety
      -> protocol.params (PARAM_SET + echo) -> vehicle
    driven by protocol.session; side sinks: journal (JSONL), viz.rerun_sink, viz.report

- ``errors``        the one error tree
- ``scenario``      the one TOML scenario loader (rejects unknown keys)
- ``core/``         pure numerics (numpy/scipy only); see its docstring
- ``protocol/``     sans-I/O state machines: parameter client, tuning session
- ``link/``         MAVLink connection, verified parameter I/O, telemetry by vehicle profile, tlog
- ``profiles/``     vehicle profiles as data (TOML): sitl, ardupilot_plane, px4_fixedwing
- ``journal``       append-only JSONL session journal; resume and replay
- ``app``           the live driver: link -> core -> protocol (``groundtune tune``)
- ``builtin_sitl``  the built-in SITL as a background process
- ``simdrive``      the same session driven in process against the SITL (no sockets)
- ``montecarlo``    campaigns of in-process sessions scored by the truth oracle
- ``information_bound`` the Cramer-Rao flight time a strategy is compared with
- ``diagnosis``     where campaign sessions go wrong; counterfactual Gauss-Newton steps
- ``summary``       the final report of a session (text and JSON)
- ``viz/``          Rerun live view (the only rerun import) and the static report figures
- ``testing/``      fault-injecting UDP relay and synthetic flights for tests
- ``csvio``         CSV records for ``groundtune identify``
- ``cli``           command line, one module per subcommand in ``commands/``
"""

__version__ = "0.1.0"
