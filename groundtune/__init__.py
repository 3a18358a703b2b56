"""groundtune: tune flight-control gains in flight by the Learn-to-Fly method.

J. Grauer (NASA), "A Learn-to-Fly Approach for Adaptively Tuning Flight Control Systems":
identify the closed-loop low-order equivalent system from flight data, compute the short-period
metrics with their uncertainty, and take Gauss-Newton steps on the gains until the metrics are
within the threshold of their targets.

Map of the package, in data-flow order::

    MAVLink bytes -> link.connection -> link.telemetry (link.signal_map)
      -> core.maneuvers (ShortPeriodRecord)
      -> core.fourier -> core.delay -> core.regression -> core.loes -> core.metrics
         (frequency-response method: core.freqresp -> core.es_match for the LOES)
      -> core.tuner (core.strategies, core.joint, core.placement) -> core.safety
      -> protocol.params (PARAM_SET + echo) -> vehicle
    driven by protocol.session (its steps in protocol.session_steps) from
    session.live_driver, set up by session.app; side sinks: session.journal (JSONL),
    viz.rerun_sink, viz.report

- ``errors``        the one error tree
- ``signing_key``, ``toml_file``  the two small file readers shared with sitl_bridge
- ``core/``         pure numerics (numpy/scipy only); see its docstring
- ``protocol/``     sans-I/O state machines: parameter client, tuning session
- ``link/``         all MAVLink knowledge: connection, verified parameter I/O, telemetry by vehicle
                    profile (signal_map), tlog
- ``profiles/``     vehicle profiles as data (TOML): sitl, ardupilot_plane, px4_fixedwing
- ``session/``      the live session: scenario loader, built-in SITL process, its setup (app)
                    and live driver (live_driver), journal and its history, summary, CSV
                    records
- ``evaluation/``   in-process sessions against the SITL (simdrive, variants, targets, run_record,
                    sim_setup), Monte Carlo campaigns, information bound, diagnosis (the only
                    part that imports sitl_bridge)
- ``viz/``          Rerun live view (rerun_sink/rerun_blueprint: the only rerun imports) and the
                    static report (report_data, report_figures, report)
- ``testing/``      fault-injecting UDP relay and synthetic flights for tests
- ``cli``           command line, one module per subcommand in ``commands/``
"""

__version__ = "0.1.0"
