"""Invariance of the identified short period to the maneuver: frequency response vs equation error.

For each gain point × maneuver variant, one noise-free maneuver of the nonlinear SITL is
identified by both methods of :func:`groundtune.core.identify.identify` and compared with the
truth (:func:`sitl_bridge.truth.truth`): the joint q/η + a_z/η equivalent-system match of the
linearized closed loop over the band. Beside it, per gain point, the truth's confirmation on
the noise-free nonlinear loop (periodic multisine at 1° peak) with its mismatch cost.

Rows: multisine 8/10/12 s at 1°, 10 s at 0.5°, a linear sweep over the band (10 s),
lead/tail 0.5/1.0/1.5 s, a 2° multisine with the mismatch cost (the nonlinear row), and the
same maneuver variants at 0.1°, where the airframe is linear (at 0.5-1° the SITL loop's
amplitude-dependent response already moves the fits: the mismatch cost says so).
Equation error holds the delay at the open-loop stick-to-elevator value (the paper's procedure,
``--ee-tau``). Prints JSON, then a table. Usage::

    python bench/invariance.py [--gains open,paper,target_06_6] [--quick]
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

from groundtune.core.excitation import ExcitationSpec  # noqa: E402
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from groundtune.errors import GroundtuneError  # noqa: E402
from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402
from sitl_bridge.truth import truth  # noqa: E402

GAIN_POINTS = {
    "open": (0.0, 0.0),
    "paper": (-0.1564, 0.068),          # the paper scenario's final gains
    "target_06_6": (-0.2381, 0.0584),   # target_06_6's final gains (simdrive.target_gains)
}
BAND = (0.2, 2.0)

# name, shape, amplitude [deg], duration [s], lead = tail [s]
VARIANTS = [
    ("multisine 10 s 1° 1.5", "multisine", 1.0, 10.0, 1.5),
    ("multisine 8 s", "multisine", 1.0, 8.0, 1.5),
    ("multisine 12 s", "multisine", 1.0, 12.0, 1.5),
    ("amplitude 0.5°", "multisine", 0.5, 10.0, 1.5),
    ("sweep 10 s", "sweep", 1.0, 10.0, 1.5),
    ("lead/tail 0.5", "multisine", 1.0, 10.0, 0.5),
    ("lead/tail 1.0", "multisine", 1.0, 10.0, 1.0),
    ("amplitude 2° (nonlinear)", "multisine", 2.0, 10.0, 1.5),
    ("0.1°: multisine 10 s", "multisine", 0.1, 10.0, 1.5),
    ("0.1°: multisine 8 s", "multisine", 0.1, 8.0, 1.5),
    ("0.1°: multisine 12 s", "multisine", 0.1, 12.0, 1.5),
    ("0.1°: sweep 10 s", "sweep", 0.1, 10.0, 1.5),
    ("0.1°: lead/tail 0.5", "multisine", 0.1, 10.0, 0.5),
    ("0.1°: lead/tail 1.0", "multisine", 0.1, 10.0, 1.0),
]
QUICK = [VARIANTS[8], VARIANTS[0]]  # the linear range and the scenario's 1° maneuver


def measure(gains: tuple[float, float], variant: tuple[str, str, float, float, float],
            ee_tau_s: float) -> dict[str, object]:
    """One row: both methods on one noise-free maneuver (errors in % of the q/a_z truth)."""
    name, shape, amp, dur, lt = variant
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec(shape, math.radians(amp), dur, BAND[0], BAND[1])  # type: ignore[arg-type]
    rec = fly_maneuver(Simulation(cfg, seed=0), spec, lead_s=lt, tail_s=lt)
    ref = truth(gains[0], gains[1], band_hz=BAND)
    row: dict[str, object] = {"variant": name, "truth_zeta": ref.zeta,
                              "truth_omega_n": ref.omega_n}
    for method, tau in (("frequency_response", None), ("equation_error", ee_tau_s)):
        key = "fr" if method == "frequency_response" else "ee"
        try:
            idn = identify(rec, IdentifyOptions(band_hz=BAND, method=method, tau_s=tau))
        except GroundtuneError as err:
            row[f"{key}_error"] = f"{type(err).__name__}: {err}"
            continue
        zeta, wn = (float(v) for v in idn.metrics.values)
        row.update({f"{key}_zeta": zeta, f"{key}_omega_n": wn, f"{key}_tau_s": idn.delay.tau_s,
                    f"{key}_zeta_err_pct": 100.0 * (zeta / ref.zeta - 1.0),
                    f"{key}_omega_n_err_pct": 100.0 * (wn / ref.omega_n - 1.0)})
        if idn.match_cost is not None:
            row[f"{key}_cost"] = idn.match_cost
    return row


def run(points: list[str], variants: list[tuple[str, str, float, float, float]],
        ee_tau_s: float, confirm: bool = True) -> dict[str, object]:
    """All rows, with the truths of each gain point."""
    out: dict[str, object] = {"band_hz": BAND, "ee_tau_s": ee_tau_s, "points": {}}
    for point in points:
        gains = GAIN_POINTS[point]
        spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, BAND[0], BAND[1])
        ref = truth(gains[0], gains[1], band_hz=BAND, excitation=spec, confirm=confirm)
        nonlinear = ref.confirmation
        out["points"][point] = {  # type: ignore[index]
            "gains": gains,
            "truth_q_az": {"zeta": ref.zeta, "omega_n": ref.omega_n, "tau_s": ref.tau_s,
                           "cost": ref.match.cost},
            "nonlinear_1deg": None if nonlinear is None else {
                "zeta": nonlinear.zeta, "omega_n": nonlinear.omega_n, "cost": nonlinear.cost},
            "rows": [measure(gains, v, ee_tau_s) for v in variants],
        }
    return out


def _fmt(row: dict[str, object], key: str) -> str:
    if f"{key}_zeta" not in row:
        return f"{'failed':>38s}"
    z, w = row[f"{key}_zeta"], row[f"{key}_omega_n"]
    ez, ew = row[f"{key}_zeta_err_pct"], row[f"{key}_omega_n_err_pct"]
    return f"{z:6.3f} ({ez:+5.1f}%) {w:6.3f} ({ew:+5.1f}%)"  # type: ignore[str-format]


def table(result: dict[str, object]) -> str:
    """The human-readable table."""
    lines = []
    for point, data in result["points"].items():  # type: ignore[attr-defined]
        t, o = data["truth_q_az"], data["nonlinear_1deg"]
        confirmed = "" if o is None else (
            f"; nonlinear loop at 1° {o['zeta']:.4f} / {o['omega_n']:.4f} cost {o['cost']:.3f}")
        lines.append(f"\n{point} gains {data['gains']}: truth (q/a_z match) zeta {t['zeta']:.4f} "
                     f"omega_n {t['omega_n']:.4f} cost {t['cost']:.3f}{confirmed}")
        lines.append(f"{'variant':26s} {'frequency response: zeta, omega_n':38s} {'cost':>6s}  "
                     f"{'equation error: zeta, omega_n':38s}")
        for row in data["rows"]:
            cost = row.get("fr_cost")
            lines.append(f"{row['variant']:26s} {_fmt(row, 'fr')} "
                         f"{'' if cost is None else f'{cost:6.3f}':>6s}  {_fmt(row, 'ee')}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gains", default="open,paper,target_06_6")
    parser.add_argument("--quick", action="store_true", help="two variants only")
    parser.add_argument("--no-confirm", action="store_true",
                        help="skip the truth's nonlinear confirmation (slow)")
    parser.add_argument("--ee-tau", type=float, default=0.0499,
                        help="delay held by equation error [s]")
    args = parser.parse_args(argv)
    points = [p.strip() for p in args.gains.split(",")]
    result = run(points, QUICK if args.quick else VARIANTS, args.ee_tau, not args.no_confirm)
    print(json.dumps(result, indent=1, default=float))
    print(table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
