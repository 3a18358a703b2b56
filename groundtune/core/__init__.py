"""Pure numerics of groundtune: numpy and scipy only, no clocks, sockets, files or printing.

Conventions: SI units and radians everywhere (``t_s``, ``freq_hz``, ``omega`` in rad/s,
``q_rad_s``); the body-z specific force ``az_g`` is in g, down positive. Every stage returns a
frozen, named result object.

Modules in data-flow order:

- ``record``     ShortPeriodRecord: one maneuver's five signals on a uniform grid
- ``signals``    signal catalogue (names, SI units); the MAVLink mapping is link.signal_map
- ``maneuvers``  telemetry samples -> maneuver windows -> ShortPeriodRecord (resample, checks)
- ``fourier``    finite Fourier transform on a band (chirp-z + end correction; recursive)
- ``delay``      equivalent time delay from stick and elevator
- ``regression`` complex equation-error least squares with covariance
- ``loes``       short-period LOES: theta, A, B, poles
- ``metrics``    gamma = [zeta, omega_n] (and other sets), unscented transform -> R
- ``identify``   the pipeline: record -> delay -> LOES -> metrics
- ``excitation`` multisine, sweep, 3-2-1-1, doublet
- ``stick_fidelity`` a streamed stick as the vehicle flew it, against its plan
- ``loes_sim``   exact simulation of a short-period model (tests, examples, benchmarks)
- ``tuner``      the tuner's public face: decide / record (re-exports the pieces below)
- ``tuner_types`` estimates, plans, history, stop (the tuner's vocabulary)
- ``tuner_config`` the tuning problem: gains, bounds, targets, budget, strategy config
- ``tuner_steps`` Gauss-Newton, finite differences, placement proposal, stop tests
- ``strategies`` one module per strategy (paper/statistical, model_based) + registry
- ``joint``      the model-based strategy's joint gain-parameterised LOES fit
- ``placement``  pole placement and loop prediction from declared feedback terms
- ``structural_pool``, ``structural_mode`` the model-based strategy's structural mode: maneuvers
  pooled at the flown gains through the delayed loop's predicted change (issue 14)
- ``safety``     bounds, maximum step, predicted stability, estimate plausibility
"""
