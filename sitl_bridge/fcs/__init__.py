"""Flight control system of the SITL (pure: stdlib, numpy, scipy).

- ``sas``         δ_c = δ_trim + η − k_α (α − α_trim) − k_q q
- ``actuator``    transport delay + first-order lag with position and rate limits
- ``sensors``     SensorSample; seeded white noise and biases
- ``turbulence``  Dryden (MIL-F-8785C) gusts, seeded
- ``pilot``       scripted pilot: held stick + excitation playback
"""
