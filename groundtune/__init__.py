"""groundtune: tune flight-control gains in flight by the Learn-to-Fly method.

J. Grauer (NASA), "A Learn-to-Fly Approach for Adaptively Tuning Flight Control Systems":
identify the closed-loop low-order equivalent system from flight data, compute the short-period
metrics with their uncertainty, and take Gauss-Newton steps on the gains until the metrics are
within the threshold of their targets.

Map of the package, in data-flow order::

    MAVLink bytes -> link.connection -> link.telemetry -> core.maneuvers (ShortPeriodRecord)
      -> core.fourier -> core.delay -> core.regression -> core.loes -> core.metrics
      -> core.tuner -> core.safety -> protocol.params (PARAM_SET + echo) -> vehicle
    driven by protocol.session; side sinks: journal (JSONL), viz.rerun_sink, viz.report

- ``errors``    the one error tree
- ``scenario``  the one TOML scenario loader (rejects unknown keys)
- ``core/``     pure numerics (numpy/scipy only)
- ``protocol/`` sans-I/O state machines
- ``link/``     MAVLink connection, telemetry, tlog
- ``viz/``      Rerun sink and static report
- ``journal``   append-only JSONL session journal
- ``app``       wires link -> core -> protocol
- ``cli``       command line, one module per subcommand in ``commands/``
"""

__version__ = "0.1.0"
