"""Sensor-noise scatter and ±2σ coverage of the frequency-response ζ, ωn: one record vs the
sign-alternated pair (issue #14).

Per seed, the 10-s multisine at the given amplitude is flown with the SITL's sensor noise, once
with the stick as generated and once flipped (independent noise); the single record and the
pooled pair are identified and compared with the linear q/a_z truth. Prints JSON, then a table.
Usage::

    python bench/invariance_noise.py [--gains paper] [--runs 20] [--amplitude 1.0]
        [--harmonics all|odd] [--covariance residual|sensor] [--preroll]

``--harmonics odd`` flies the odd multisine (only the odd harmonics of 1/T: half the lines,
each with more power at the same peak); ``--covariance sensor`` is the quick start's setting.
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

from bench.invariance import BAND, GAIN_POINTS, fly  # noqa: E402
from bench.preroll import fly_preroll, identify_periods  # noqa: E402
from groundtune.core.excitation import ExcitationSpec, multisine_frequencies  # noqa: E402
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from groundtune.core.identify_fr import identify_frequency_response_pooled  # noqa: E402
from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.truth import truth  # noqa: E402


def run(point: str, runs: int, amplitude_deg: float, harmonics: str = "all",
        covariance: str = "residual", preroll: bool = False) -> dict[str, object]:
    """Errors, reported σ and coverage over ``runs`` seeds, single record and pair."""
    gains = GAIN_POINTS[point]
    cfg = replace(SimConfig(), k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec("multisine", math.radians(amplitude_deg), 10.0, *BAND,
                          harmonics=harmonics)  # type: ignore[arg-type]
    ref = truth(gains[0], gains[1], band_hz=BAND)
    true = np.array([ref.zeta, ref.omega_n])
    lines = (tuple(float(f) for f in multisine_frequencies(spec)) if harmonics == "odd"
             else None)  # an odd multisine is identified on its own lines, as a session does
    options = IdentifyOptions(band_hz=BAND, method="frequency_response", covariance=covariance,
                              excited_hz=lines)
    err: dict[str, list[np.ndarray]] = {"single": [], "pair": []}
    sd: dict[str, list[np.ndarray]] = {"single": [], "pair": []}
    for seed in range(1, runs + 1):
        if preroll:  # bench/preroll.py: the FR on exactly the pre-rolled period
            flights = (fly_preroll(cfg, spec, 1.5, 1.5, seed=seed),
                       fly_preroll(cfg, spec, 1.5, 1.5, sign=-1.0, seed=1000 + seed))
            found = (("single", identify_periods(flights[:1], spec, options)),
                     ("pair", identify_periods(flights, spec, options)))
        else:
            plus = fly(cfg, spec, 1.5, seed=seed)
            minus = fly(cfg, spec, 1.5, sign=-1.0, seed=1000 + seed)
            found = (("single", identify(plus, options)),
                     ("pair", identify_frequency_response_pooled((plus, minus), options)))
        for key, idn in found:
            err[key].append(np.asarray(idn.metrics.values) / true - 1.0)
            sd[key].append(np.sqrt(np.diag(np.asarray(idn.metrics.cov))) / true)
    out: dict[str, object] = {"point": point, "gains": gains, "runs": runs,
                              "amplitude_deg": amplitude_deg, "harmonics": harmonics,
                              "covariance": covariance, "preroll": preroll}
    for key in ("single", "pair"):
        e, s = np.array(err[key]), np.array(sd[key])
        out[key] = {"mean_err_pct": (100 * e.mean(axis=0)).tolist(),
                    "scatter_pct": (100 * e.std(axis=0, ddof=1)).tolist(),
                    "reported_sigma_pct": (100 * s.mean(axis=0)).tolist(),
                    "coverage_2sigma": np.mean(np.abs(e) <= 2 * s, axis=0).tolist()}
    return out


def table(result: dict[str, object]) -> str:
    """The human-readable table."""
    lines = [f"{result['point']} gains {result['gains']}, {result['amplitude_deg']}° multisine "
             f"({result.get('harmonics', 'all')} harmonics), {result['runs']} seeds (zeta, "
             f"omega_n), covariance {result.get('covariance', 'residual')}"
             + (", pre-rolled period" if result.get("preroll") else ""),
             f"{'':8s} {'mean error %':>18s} {'scatter %':>16s} {'reported σ %':>16s} "
             f"{'±2σ coverage':>16s}"]
    for key in ("single", "pair"):
        r = result[key]
        cells = [" ".join(f"{v:+7.2f}" for v in r["mean_err_pct"]),  # type: ignore[index]
                 " ".join(f"{v:7.2f}" for v in r["scatter_pct"]),  # type: ignore[index]
                 " ".join(f"{v:7.2f}" for v in r["reported_sigma_pct"]),  # type: ignore[index]
                 " ".join(f"{v:7.2f}" for v in r["coverage_2sigma"])]  # type: ignore[index]
        lines.append(f"{key:8s} {cells[0]:>18s} {cells[1]:>16s} {cells[2]:>16s} {cells[3]:>16s}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gains", default="paper", choices=sorted(GAIN_POINTS))
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--amplitude", type=float, default=1.0, help="stick peak [deg]")
    parser.add_argument("--harmonics", default="all", choices=("all", "odd"))
    parser.add_argument("--covariance", default="residual", choices=("residual", "sensor"))
    parser.add_argument("--preroll", action="store_true",
                        help="the lead plays the period's last 1.5 s; FR on the period")
    args = parser.parse_args(argv)
    result = run(args.gains, args.runs, args.amplitude, args.harmonics, args.covariance,
                 args.preroll)
    print(json.dumps(result, indent=1, default=float))
    print(table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
