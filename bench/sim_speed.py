"""Simulation speed: real-time factor of the full SITL beside a plain NumPy RK4 reference loop.

Both run in the same process and the same run (absolute times on shared machines are noisy):

- ``sitl_6dof``: ``sitl_bridge.sim.Simulation`` (nonlinear 6-DOF Ultra Stick 120, table
  aerodynamics, SAS at 50 Hz, actuator, sensors with noise at 50 Hz, RK4 at 400 Hz) flying a
  multisine maneuver with the paper's SAS gains;
- ``sitl_6dof_turbulence``: the same with Dryden turbulence;
- ``numpy_rk4_2state``: a plain NumPy RK4 loop of a 2-state linear short-period model at 400 Hz
  (``x += ...`` with ``A @ x`` per stage).

Prints one JSON object, then a table. Never asserts anything.

Usage: ``python bench/sim_speed.py [--seconds S]``
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from groundtune.core.excitation import ExcitationSpec
from sitl_bridge.config import SimConfig
from sitl_bridge.model._jit import HAVE_NUMBA
from sitl_bridge.sim import Simulation


def sitl_rtf(seconds: float, turbulence: float, fast: bool | None = None) -> float:
    """Simulated seconds per wall second of the full SITL."""
    sim = Simulation(SimConfig(k_alpha=-0.038, k_q=0.044, turbulence_w20_m_s=turbulence), seed=1,
                     fast=fast)
    sim.start_excitation(ExcitationSpec("multisine", math.radians(1.0), seconds))
    t0 = time.perf_counter()
    sim.advance(seconds)
    return seconds / (time.perf_counter() - t0)


def numpy_rk4_rtf(seconds: float, rate_hz: float = 400.0) -> float:
    """Simulated seconds per wall second of a NumPy RK4 loop of a 2-state linear model."""
    a = np.array([[-6.7, 1.0], [-19.9, -5.0]])
    b = np.array([-0.45, -86.0])
    x = np.zeros(2)
    h = 1.0 / rate_hz
    n = int(seconds * rate_hz)
    t0 = time.perf_counter()
    for k in range(n):
        u = 0.01 * math.sin(2.0 * math.pi * k * h)
        k1 = a @ x + b * u
        k2 = a @ (x + 0.5 * h * k1) + b * u
        k3 = a @ (x + 0.5 * h * k2) + b * u
        k4 = a @ (x + h * k3) + b * u
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return seconds / (time.perf_counter() - t0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per case")
    args = parser.parse_args()
    t0 = time.perf_counter()
    Simulation().advance(0.1)  # tables, trim and (with numba) compilation outside the timing
    warmup = time.perf_counter() - t0
    results = {
        "sitl_6dof": sitl_rtf(args.seconds, 0.0),
        "sitl_6dof_turbulence": sitl_rtf(args.seconds, 2.0),
        "sitl_6dof_pure_python": sitl_rtf(args.seconds, 0.0, fast=False),
        "numpy_rk4_2state": numpy_rk4_rtf(args.seconds),
    }
    ratio = results["sitl_6dof"] / results["numpy_rk4_2state"]
    report = {"real_time_factor": results, "sitl_over_numpy_rk4": ratio,
              "simulated_s_per_case": args.seconds, "integration_rate_hz": 400.0,
              "fcs_rate_hz": 50.0, "sensor_rate_hz": 50.0, "warmup_s": warmup,
              "compiled_path": HAVE_NUMBA}
    print(json.dumps(report, indent=2))
    print(f"{'case':24s} {'real-time factor':>18s}")
    for name, rtf in results.items():
        print(f"{name:24s} {rtf:18.1f}")
    print(f"{'sitl / numpy rk4':24s} {ratio:18.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
