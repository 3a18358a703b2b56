"""Pure numerics of groundtune: numpy and scipy only, no clocks, sockets, files or printing.

Conventions: SI units and radians everywhere (``t_s``, ``freq_hz``, ``omega`` in rad/s,
``q_rad_s``); the body-z specific force ``az_g`` is in g, down positive. Every stage returns a
frozen, named result object.

Modules in data-flow order:

- ``record``     ShortPeriodRecord: one maneuver's five signals on a uniform grid
- ``signals``    signal catalogue (names, SI units); the MAVLink mapping is link.signal_map
- ``maneuvers``  telemetry samples -> maneuver windows -> ShortPeriodRecord (resample, checks)
- ``sign_pair``  a sign-paired maneuver's record cut into its two halves' windows
- ``fourier``    finite Fourier transform on a band (chirp-z + end correction; recursive)
- ``delay``      equivalent time delay from stick and elevator
- ``regression`` complex equation-error least squares with covariance
- ``loes``       short-period LOES: theta, A, B, poles
- ``metrics``    gamma = [zeta, omega_n] (and other sets), unscented transform -> R
- ``identify``   the pipeline: record -> delay -> LOES -> metrics (``identify_base``: options,
                 result, shared front end; ``identify_fr``: the frequency-response method)
- ``freqresp``   outputs referenced to the stick on the raw sample times, pooling of records;
                 its parts ``fr_samples`` (samples, transform, trim and end values) and
                 ``fr_grid`` (excited frequencies, log-frequency quadrature of the truth's grid)
- ``loop_noise`` the sensor noise a SAS feeds back, from the reported elevator
- ``es_match``   the LOES and its delay by weighted frequency-response matching; its parts
                 ``es_problem`` (LOES responses, transient-corrected residuals, the truth's
                 cost), ``es_transient`` (a finite record's transients), ``es_start`` (delay
                 grid, equation-error starts), ``es_covariance`` (noise models, sandwich)
- ``attitude_es`` pitch-attitude command response as a second-order equivalent system
- ``mismatch``   the warning when the LOES does not describe the maneuver's response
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
- ``gauss_newton`` the placements' forward-difference Gauss-Newton (state carried between
                 evaluations) and the central-difference Jacobian
- ``delayed_placement`` pole placement with the identified delay in the feedback path
- ``margins``    stability and gain/phase margins of the loop with its delay and actuator lag
- ``es_prediction`` the ES match of a model's noise-free loop on a log grid (structural
                 prediction as the metrics are measured; its grid fit serves the next)
- ``measured_reclose`` the identifier's measured response re-closed at other gains, its ES
                 matches and the placement on them (``structural_prediction = "measured"``)
- ``structural_pool``, ``structural_mode`` the model-based strategy's structural mode: maneuvers
  pooled at the flown gains through the delayed loop's predicted change (issue 14)
- ``safety``     bounds, maximum step, predicted stability, estimate plausibility
"""
