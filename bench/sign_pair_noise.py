"""Sensor-noise scatter vs reported sigma of zeta, omega_n from ONE sign-paired maneuver
(``u``, 3 s, ``-u``, identified by ``identify`` from the scenario-style options), issue 14.

Per seed, the 10-s 1° multisine pair is flown on the nonlinear SITL with its sensor noise and
identified (frequency response, q and a_z, the two windows pooled); errors against the
estimator-free truth. ``--no-alpha-noise`` removes only the alpha sensor's noise (alpha is not an
output of the q/a_z match, it only reaches the outputs through the SAS): the diagnostic of why
the reported zeta sigma is short at closed-loop gains. Prints JSON, then a table. Usage::

    python bench/sign_pair_noise.py [--gains paper|open] [--runs 30] [--no-alpha-noise]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import sitl_bridge.config as sim_config_module  # noqa: E402
from groundtune.core.excitation import ExcitationSpec  # noqa: E402
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402
from sitl_bridge.truth import truth  # noqa: E402

GAINS = {"paper": (-0.1564, 0.068), "open": (0.0, 0.0)}
BAND = (0.2, 2.0)


def run(point: str, runs: int, alpha_noise: bool) -> dict[str, object]:
    """Mean error, scatter, mean reported sigma and +-2 sigma coverage [%] over the seeds."""
    if not alpha_noise:
        sim_config_module.DEFAULT_SENSOR_SIGMA["alpha_rad"] = 0.0
    gains = GAINS[point]
    cfg = replace(SimConfig(), k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND, sign_pair_gap_s=3.0)
    ref = truth(*gains, band_hz=BAND)
    true = np.array([ref.zeta, ref.omega_n])
    opts = IdentifyOptions(band_hz=BAND, method="frequency_response",
                           sign_pair_s=(1.5, 10.0, 3.0))
    err, sd = [], []
    for seed in range(1, runs + 1):
        idn = identify(fly_maneuver(Simulation(cfg, seed=seed), spec, lead_s=1.5, tail_s=1.5),
                       opts)
        err.append(np.asarray(idn.metrics.values) / true - 1.0)
        sd.append(np.sqrt(np.diag(np.asarray(idn.metrics.cov))) / true)
    e, s = np.array(err), np.array(sd)
    return {"gains": point, "runs": runs, "alpha_noise": alpha_noise,
            "mean_err_pct": (100 * e.mean(axis=0)).tolist(),
            "scatter_pct": (100 * e.std(axis=0, ddof=1)).tolist(),
            "reported_sigma_pct": (100 * s.mean(axis=0)).tolist(),
            "coverage_2sigma": np.mean(np.abs(e) <= 2 * s, axis=0).tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gains", choices=sorted(GAINS), default="paper")
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--no-alpha-noise", action="store_true")
    args = parser.parse_args()
    row = run(args.gains, args.runs, not args.no_alpha_noise)
    print(json.dumps(row))
    print(f"{'':10s} {'mean err %':>12s} {'scatter %':>12s} {'reported σ %':>13s} "
          f"{'±2σ coverage':>13s}")
    for i, name in enumerate(("zeta", "omega_n")):
        print(f"{name:10s} {row['mean_err_pct'][i]:12.3f} {row['scatter_pct'][i]:12.3f} "  # type: ignore[index]
              f"{row['reported_sigma_pct'][i]:13.3f} {row['coverage_2sigma'][i]:13.2f}")  # type: ignore[index]


if __name__ == "__main__":
    main()
