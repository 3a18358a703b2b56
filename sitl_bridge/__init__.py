"""sitl_bridge: a Python SITL surrogate of the NASA FASER Ultra Stick 120 that speaks MAVLink.

Modules in data-flow order:

- ``config``     SimConfig: flight condition, rates, noise, turbulence, actuator (no file I/O)
- ``scenario_sim`` a scenario's simulator tables ([flight], [sitl], start gains) -> SimConfig
- ``aero_data``  reads the aerodynamic data file for the pure model (the edge)
- ``model/``     pure physics: atmosphere, aerodynamic tables + calibration, propulsion,
                 6-DOF rigid body, RK4 integration, trim, numerical linearization
- ``fcs/``       stability augmentation, actuators, sensors, Dryden turbulence, scripted pilot
- ``sim_build``  the parts a Simulation is built from: default airframe + trim (cached),
                 outer loops, turbulence
- ``envelope``   the flight envelope (departure_reason) and VehicleDeparted
- ``sim``        Simulation: airframe + FCS + sensors advanced in vehicle time; fly_maneuver
- ``truth/``     the truth: the estimator-free equivalent-system match at given gains
- ``params``     a sans-I/O parameter server over the one table of vehicle parameters
- ``param_table`` that table (names, types, defaults, bounds) and the value encodings
- ``server/``    the MAVLink endpoint (UDP/TCP), telemetry streams, clock, signing
- ``cli``        ``python -m sitl_bridge`` / ``groundtune sitl``
"""
