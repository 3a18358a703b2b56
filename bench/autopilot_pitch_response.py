"""θ/θ_cmd of the ArduPlane-style (FBWA) and PX4-style (STABILIZED) surrogate loops vs two
gains: the noise-free, calm-air nonlinear response fitted by a second-order equivalent system
with delay (:mod:`sitl_bridge.personalities.response`), at the paper's condition (Ultra Stick
120, 80 ft/s, 1000 ft), every other parameter at the personality's default.

Also prints the finite-difference sensitivity ∂(ζ, ωn)/∂(gains) at the defaults.

Prints one JSON object, then a table. Never asserts anything.

Usage: ``python bench/autopilot_pitch_response.py [--autopilot arduplane|px4|both]
[--amplitude-deg A]``
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from groundtune.errors import GroundtuneError
from sitl_bridge.personalities import get_personality
from sitl_bridge.personalities.response import fit_second_order, measure_theta_response

#: (gain 1, values), (gain 2, values) per personality.
GRIDS: dict[str, tuple[tuple[str, tuple[float, ...]], tuple[str, tuple[float, ...]]]] = {
    "arduplane": (("PTCH2SRV_TCONST", (0.25, 0.35, 0.5, 0.7)),
                  ("PTCH_RATE_P", (0.08, 0.15, 0.25, 0.35))),
    "px4": (("FW_P_TC", (0.25, 0.4, 0.6)), ("FW_PR_P", (0.04, 0.08, 0.15, 0.3))),
}


def point(autopilot: str, params: dict[str, float], amplitude_deg: float) -> dict[str, float]:
    """ζ, ωn, τ and the mismatch at one gain set (NaN when the airplane departs)."""
    try:
        fit = fit_second_order(measure_theta_response(autopilot, params,
                                                      amplitude_deg=amplitude_deg))
    except GroundtuneError:
        return {**params, "zeta": math.nan, "omega_n": math.nan, "tau_s": math.nan,
                "mismatch": math.nan}
    return {**params, "zeta": fit.zeta, "omega_n": fit.omega_n_rad_s, "tau_s": fit.tau_s,
            "mismatch": fit.mismatch}


def sensitivity(autopilot: str, amplitude_deg: float) -> dict[str, object]:
    """Central differences (±10 %) of (ζ, ωn) in both gains at the defaults."""
    (g1, _), (g2, _) = GRIDS[autopilot]
    defaults = get_personality(autopilot).defaults()
    rows = []
    for name in (g1, g2):
        k = defaults[name]
        hi = point(autopilot, {name: 1.1 * k}, amplitude_deg)
        lo = point(autopilot, {name: 0.9 * k}, amplitude_deg)
        rows.append([(hi["zeta"] - lo["zeta"]) / (0.2 * k),
                     (hi["omega_n"] - lo["omega_n"]) / (0.2 * k)])
    jac = np.array(rows).T  # rows: zeta, omega_n; columns: gain 1, gain 2
    return {"gains": [g1, g2], "defaults": [defaults[g1], defaults[g2]],
            "d_zeta_omega_d_gains": jac.tolist(),
            "condition": float(np.linalg.cond(jac)) if np.all(np.isfinite(jac)) else math.nan}


def run(autopilot: str, amplitude_deg: float) -> dict[str, object]:
    """The grid, the default point and the sensitivity of one personality."""
    (g1, v1), (g2, v2) = GRIDS[autopilot]
    grid = [point(autopilot, {g1: a, g2: b}, amplitude_deg) for a in v1 for b in v2]
    return {"default": point(autopilot, {}, amplitude_deg), "grid": grid,
            "sensitivity": sensitivity(autopilot, amplitude_deg)}


def main() -> int:
    """Run and print (JSON, then a table)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--autopilot", choices=("arduplane", "px4", "both"), default="both")
    parser.add_argument("--amplitude-deg", type=float, default=1.0,
                        help="peak pitch command of the multisine [deg]")
    args = parser.parse_args()
    names = ("arduplane", "px4") if args.autopilot == "both" else (args.autopilot,)
    result = {name: run(name, args.amplitude_deg) for name in names}
    print(json.dumps(result, indent=None, default=float))
    for name, res in result.items():
        (g1, _), (g2, _) = GRIDS[name]
        print(f"\n{name}: theta/theta_cmd second-order equivalent (noise-free, nonlinear)")
        print(f"{g1:>16} {g2:>12} {'zeta':>7} {'wn rad/s':>9} {'tau s':>7} {'mismatch':>9}")
        rows = [res["default"]] + list(res["grid"])  # type: ignore[operator]
        for i, r in enumerate(rows):
            d = get_personality(name).defaults()
            a, b = r.get(g1, d[g1]), r.get(g2, d[g2])
            tag = "  (defaults)" if i == 0 else ""
            print(f"{a:16.3f} {b:12.3f} {r['zeta']:7.3f} {r['omega_n']:9.3f} {r['tau_s']:7.3f}"
                  f" {r['mismatch']:9.2f}{tag}")
        sens = res["sensitivity"]
        print(f"d(zeta, wn)/d({g1}, {g2}) at defaults: {sens['d_zeta_omega_d_gains']}, "  # type: ignore[index]
              f"condition {sens['condition']:.1f}")  # type: ignore[index]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
