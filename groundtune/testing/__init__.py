"""Test helpers that ship with groundtune (no test framework needed).

- ``relay``  a seeded, bounded, fault-injecting UDP relay (drop, delay, duplicate, reorder,
  corrupt, cut) to put between a ground station and a vehicle
- ``synth``  a synthetic recorded flight with known truth, as MAVLink frames / a .tlog
"""
