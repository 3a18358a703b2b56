"""Pure physics of the SITL airframe (stdlib, numpy, scipy; optional numba).

- ``atmosphere``     ISA troposphere
- ``aerodynamics``   NASA FASER tables on fixed grids + pitch calibration (ΔCmα, Cmq_eff)
- ``frames``         stability ↔ body axes, air data
- ``propulsion``     thrust = throttle × T_max
- ``rigid_body``     flat-earth 6-DOF equations
- ``plant``          the Plant interface (derivatives, outputs, trim) any airframe implements
- ``ultrastick120``  the Ultra Stick 120 Plant
- ``trim``           straight-and-level trim
- ``linearization``  numerical Jacobians and modes
- ``integration``    RK4 step
- ``_jit``           optional compiled path of the Ultra Stick 120 + actuator (numba)
"""
