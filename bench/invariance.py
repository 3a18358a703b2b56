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
``--ee-tau``). Beside each single record, the frequency-response method on the sign-alternated
pair (the same maneuver flown with the stick sign flipped, pooled by
:func:`groundtune.core.identify_fr.identify_frequency_response_pooled`): the airframe's
even-order response, which on one record moves zeta by -7 % / +8 % at 1° (paper gains) and
grows in proportion to the amplitude, cancels in the pair. ``--transient-aware`` runs the
frequency-response method with the spline quadrature onto the truth's grid and the phugoid's
continuation in the end transient (``IdentifyOptions(quadrature="spline", phugoid=True)``,
:mod:`groundtune.core.es_transient`). Prints JSON, then a table. Usage::

    python bench/invariance.py [--gains open,paper,target_06_6] [--quick] [--transient-aware]
        [--harmonics all|odd] [--preroll]

``--harmonics odd`` flies every multisine row as an odd multisine (only the odd harmonics of
1/T) and identifies its frequency response on those lines (``excited_hz``). ``--preroll`` flies
the multisine rows with the periodic pre-roll of bench/preroll.py (the lead plays the period's
last lead_s after a 0.3-s quiet head; the frequency response on exactly the period, single and
+/- pair; no equation-error column).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from groundtune.core.excitation import (  # noqa: E402
    ExcitationSpec,
    generate,
    multisine_frequencies,
)
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from groundtune.core.identify_fr import identify_frequency_response_pooled  # noqa: E402
from groundtune.core.mismatch import MISMATCH_WARN_COST  # noqa: E402
from groundtune.core.record import ShortPeriodRecord  # noqa: E402
from groundtune.errors import GroundtuneError  # noqa: E402
from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.sim import Simulation  # noqa: E402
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
QUICK = [VARIANTS[8], VARIANTS[0], VARIANTS[3]]  # the linear range, the scenario's 1°, 0.5°
TRANSIENT_AWARE: dict[str, object] = {"quadrature": "spline", "phugoid": True}
FR_EXTRA: dict[str, object] = {}  # the frequency-response IdentifyOptions (--transient-aware)
HARMONICS = ["all"]  # the multisine rows' harmonics (--harmonics)
PREROLL = [False]  # the multisine rows with the periodic pre-roll (--preroll, bench/preroll.py)


def _fr_options(extra: dict[str, object] | None,
                spec: ExcitationSpec | None = None) -> IdentifyOptions:
    """The frequency-response options; an odd multisine on its own lines."""
    lines = None
    if spec is not None and spec.shape == "multisine" and spec.harmonics == "odd":
        lines = tuple(float(f) for f in multisine_frequencies(spec))
    return IdentifyOptions(band_hz=BAND, method="frequency_response", excited_hz=lines,
                           **(FR_EXTRA if extra is None else extra))  # type: ignore[arg-type]


def _spec(shape: str, amp_deg: float, duration_s: float) -> ExcitationSpec:
    """The row's excitation, a multisine with the --harmonics lines."""
    return ExcitationSpec(shape, math.radians(amp_deg), duration_s,  # type: ignore[arg-type]
                          BAND[0], BAND[1],
                          harmonics=HARMONICS[0] if shape == "multisine" else "all")  # type: ignore[arg-type]


def fly(cfg: SimConfig, spec: ExcitationSpec, lead_tail_s: float, sign: float = 1.0,
        then_flipped_after_s: float | None = None, seed: int = 0) -> ShortPeriodRecord:
    """One maneuver of the nonlinear SITL from trim, the stick signal times ``sign`` (±1);
    with ``then_flipped_after_s`` the same signal again with the sign flipped, that long after
    the first ended (one maneuver holding both halves of the pair). ``seed``: sensor noise."""
    sim = Simulation(cfg, seed=seed)
    signal = generate(spec, 1.0 / cfg.integration_rate_hz)
    sim.start_recording()
    sim.advance(lead_tail_s)
    sim.start_input(np.asarray(signal.t_s), sign * np.asarray(signal.u_rad))
    if then_flipped_after_s is not None:
        sim.advance(spec.duration_s + then_flipped_after_s)
        sim.start_input(np.asarray(signal.t_s), -sign * np.asarray(signal.u_rad))
    sim.advance(spec.duration_s + lead_tail_s)
    return record_of(sim, sim.stop_recording())


def record_of(sim: Simulation, samples: list[Any]) -> ShortPeriodRecord:
    """The record of the sensor samples ``samples`` of ``sim``."""
    return ShortPeriodRecord(
        t_s=np.array([x.t_s for x in samples]), alpha_rad=np.array([x.alpha_rad for x in samples]),
        q_rad_s=np.array([x.q_rad_s for x in samples]), az_g=np.array([x.az_g for x in samples]),
        eta_rad=np.array([x.eta_rad for x in samples]),
        delta_rad=np.array([x.delta_rad for x in samples]), v0_m_s=sim.trim.airspeed_m_s)


def window(rec: ShortPeriodRecord, t0_s: float, span_s: float) -> ShortPeriodRecord:
    """The samples of ``rec`` in ``[t0, t0 + span]`` (times from the record's start)."""
    t = rec.t_s - rec.t_s[0]
    keep = (t >= t0_s - 1e-9) & (t <= t0_s + span_s + 1e-9)
    return replace(rec, t_s=rec.t_s[keep], alpha_rad=rec.alpha_rad[keep],
                   q_rad_s=rec.q_rad_s[keep], az_g=rec.az_g[keep], eta_rad=rec.eta_rad[keep],
                   delta_rad=rec.delta_rad[keep])


def one_maneuver_pair(gains: tuple[float, float], amp_deg: float = 1.0, gap_s: float = 3.0,
                      lead_tail_s: float = 1.5, fr_extra: dict[str, object] | None = None
                      ) -> dict[str, object]:
    """The 10-s multisine and its sign-flipped copy ``gap_s`` apart in one maneuver, cut into
    two windows (each lead + 10 s + tail, the second's lead inside the gap) and pooled."""
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = _spec("multisine", amp_deg, 10.0)
    rec = fly(cfg, spec, lead_tail_s, then_flipped_after_s=gap_s)
    span = spec.duration_s + 2.0 * lead_tail_s
    halves = (window(rec, 0.0, span), window(rec, spec.duration_s + gap_s, span))
    row: dict[str, object] = {"amplitude_deg": amp_deg, "gap_s": gap_s}
    try:
        _metrics(row, "pair", identify_frequency_response_pooled(
            halves, _fr_options(fr_extra, spec)), truth(gains[0], gains[1], band_hz=BAND))
    except GroundtuneError as err:
        row["pair_error"] = f"{type(err).__name__}: {err}"
    return row


def _metrics(row: dict[str, object], key: str, idn: object, ref: object) -> None:
    zeta, wn = (float(v) for v in idn.metrics.values)  # type: ignore[attr-defined]
    row.update({f"{key}_zeta": zeta, f"{key}_omega_n": wn,
                f"{key}_tau_s": idn.delay.tau_s,  # type: ignore[attr-defined]
                f"{key}_zeta_err_pct": 100.0 * (zeta / ref.zeta - 1.0),  # type: ignore[attr-defined]
                f"{key}_omega_n_err_pct": 100.0 * (wn / ref.omega_n - 1.0)})  # type: ignore[attr-defined]
    if idn.match_cost is not None:  # type: ignore[attr-defined]
        row[f"{key}_cost"] = idn.match_cost  # type: ignore[attr-defined]


def measure(gains: tuple[float, float], variant: tuple[str, str, float, float, float],
            ee_tau_s: float, fr_extra: dict[str, object] | None = None) -> dict[str, object]:
    """One row: both methods on one noise-free maneuver, and the frequency-response method on
    the sign-alternated pair (``pair``); errors in % of the q/a_z truth."""
    name, shape, amp, dur, lt = variant
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = _spec(shape, amp, dur)
    ref = truth(gains[0], gains[1], band_hz=BAND)
    row: dict[str, object] = {"variant": name, "truth_zeta": ref.zeta,
                              "truth_omega_n": ref.omega_n}
    if PREROLL[0] and shape == "multisine":
        return _measure_preroll(row, cfg, spec, lt, fr_extra, ref)
    rec = fly(cfg, spec, lt)
    for key, opts in (("fr", _fr_options(fr_extra, spec)),
                      ("ee", IdentifyOptions(band_hz=BAND, tau_s=ee_tau_s))):
        try:
            _metrics(row, key, identify(rec, opts), ref)
        except GroundtuneError as err:
            row[f"{key}_error"] = f"{type(err).__name__}: {err}"
    try:
        pair = (rec, fly(cfg, spec, lt, sign=-1.0))
        _metrics(row, "pair", identify_frequency_response_pooled(
            pair, _fr_options(fr_extra, spec)), ref)
    except GroundtuneError as err:
        row["pair_error"] = f"{type(err).__name__}: {err}"
    return row


def _measure_preroll(row: dict[str, object], cfg: SimConfig, spec: ExcitationSpec,
                     lead_tail_s: float, fr_extra: dict[str, object] | None,
                     ref: object) -> dict[str, object]:
    """:func:`measure` with the periodic pre-roll (bench/preroll.py): the frequency response
    on the analysed period of one maneuver and of the +/- pair, pooled."""
    from bench.preroll import fly_preroll, identify_periods

    row["preroll"] = True
    row["ee_error"] = "not run with --preroll"
    opts = _fr_options(fr_extra, spec)
    plus = fly_preroll(cfg, spec, lead_tail_s, lead_tail_s)
    for key, flights in (("fr", (plus,)),
                         ("pair", (plus, fly_preroll(cfg, spec, lead_tail_s, lead_tail_s,
                                                     sign=-1.0)))):
        try:
            _metrics(row, key, identify_periods(flights, spec, opts), ref)
        except GroundtuneError as err:
            row[f"{key}_error"] = f"{type(err).__name__}: {err}"
    return row


def run(points: list[str], variants: list[tuple[str, str, float, float, float]],
        ee_tau_s: float, confirm: bool = True) -> dict[str, object]:
    """All rows, with the truths of each gain point."""
    out: dict[str, object] = {"band_hz": BAND, "ee_tau_s": ee_tau_s, "fr_options": FR_EXTRA,
                              "harmonics": HARMONICS[0], "preroll": PREROLL[0], "points": {}}
    for point in points:
        gains = GAIN_POINTS[point]
        spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, BAND[0], BAND[1])
        ref = truth(gains[0], gains[1], band_hz=BAND, excitation=spec, confirm=confirm)
        nonlinear = ref.confirmation
        at_2deg = truth(gains[0], gains[1], band_hz=BAND, confirm=confirm,
                        excitation=replace(spec, amplitude_rad=math.radians(2.0))).confirmation
        out["points"][point] = {  # type: ignore[index]
            "gains": gains,
            "truth_q_az": {"zeta": ref.zeta, "omega_n": ref.omega_n, "tau_s": ref.tau_s,
                           "cost": ref.match.cost},
            "nonlinear_1deg": None if nonlinear is None else {
                "zeta": nonlinear.zeta, "omega_n": nonlinear.omega_n, "cost": nonlinear.cost},
            "nonlinear_2deg": None if at_2deg is None else {
                "zeta": at_2deg.zeta, "omega_n": at_2deg.omega_n, "cost": at_2deg.cost},
            "rows": [measure(gains, v, ee_tau_s) for v in variants],
            "one_maneuver_pair_1deg": one_maneuver_pair(gains),
        }
    return out


def _fmt(row: dict[str, object], key: str) -> str:
    if f"{key}_zeta" not in row:
        return f"{'failed':>38s}"
    z, w = row[f"{key}_zeta"], row[f"{key}_omega_n"]
    ez, ew = row[f"{key}_zeta_err_pct"], row[f"{key}_omega_n_err_pct"]
    return f"{z:6.3f} ({ez:+5.1f}%) {w:6.3f} ({ew:+5.1f}%)"  # type: ignore[str-format]


def _cost(cost: object) -> str:
    if cost is None:
        return f"{'':7s}"
    flag = "*" if float(cost) > MISMATCH_WARN_COST else " "  # type: ignore[arg-type]
    return f"{float(cost):6.3f}{flag}"  # type: ignore[arg-type]


def table(result: dict[str, object]) -> str:
    """The human-readable table."""
    lines = [f"frequency-response options: {result.get('fr_options') or 'the defaults'}; "
             f"multisine harmonics: {result.get('harmonics', 'all')}"
             + ("; multisine rows pre-rolled (the maneuver pair is not)"
                if result.get("preroll") else "")]
    for point, data in result["points"].items():  # type: ignore[attr-defined]
        t, o, o2 = data["truth_q_az"], data["nonlinear_1deg"], data.get("nonlinear_2deg")
        confirmed = "" if o is None else (
            f"; nonlinear loop at 1° {o['zeta']:.4f} / {o['omega_n']:.4f} cost {o['cost']:.3f}")
        if o2 is not None:
            confirmed += (f", at 2° {o2['zeta']:.4f} / {o2['omega_n']:.4f} cost {o2['cost']:.3f}"
                          f"{' (NONLINEAR)' if o2['cost'] > MISMATCH_WARN_COST else ''}")
        lines.append(f"\n{point} gains {data['gains']}: truth (q/a_z match) zeta {t['zeta']:.4f} "
                     f"omega_n {t['omega_n']:.4f} cost {t['cost']:.3f}{confirmed}")
        one = data["one_maneuver_pair_1deg"]
        lines.append(f"+u, {one['gap_s']:g} s, -u in one maneuver at 1° (two windows, pooled): "
                     f"{_fmt(one, 'pair')} cost {one.get('pair_cost', float('nan')):.3f}")
        lines.append(f"{'variant':26s} {'frequency response: zeta, omega_n':38s} {'cost':>6s}  "
                     f"{'FR on the +/- pair: zeta, omega_n':38s} {'cost':>6s}  "
                     f"{'equation error: zeta, omega_n':38s}")
        for row in data["rows"]:
            cost, pair_cost = row.get("fr_cost"), row.get("pair_cost")
            lines.append(f"{row['variant']:26s} {_fmt(row, 'fr')} {_cost(cost)}  "
                         f"{_fmt(row, 'pair')} {_cost(pair_cost)}  {_fmt(row, 'ee')}")
    lines.append(f"\ncost: mismatch per point over q and a_z; * above {MISMATCH_WARN_COST:g}, "
                 "where a session warns (groundtune.core.mismatch)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gains", default="open,paper,target_06_6")
    parser.add_argument("--quick", action="store_true", help="three variants only")
    parser.add_argument("--no-confirm", action="store_true",
                        help="skip the truth's nonlinear confirmation (slow)")
    parser.add_argument("--ee-tau", type=float, default=0.0499,
                        help="delay held by equation error [s]")
    parser.add_argument("--transient-aware", action="store_true",
                        help="frequency response with quadrature='spline', phugoid=True")
    parser.add_argument("--harmonics", default="all", choices=("all", "odd"),
                        help="the multisine rows' harmonics (odd: the odd k/T only)")
    parser.add_argument("--preroll", action="store_true",
                        help="multisine rows: the lead plays the period's last lead_s, the FR "
                             "is taken on exactly the period (bench/preroll.py)")
    args = parser.parse_args(argv)
    HARMONICS[0] = args.harmonics
    PREROLL[0] = args.preroll
    FR_EXTRA.clear()
    FR_EXTRA.update(TRANSIENT_AWARE if args.transient_aware else {})
    points = [p.strip() for p in args.gains.split(",")]
    result = run(points, QUICK if args.quick else VARIANTS, args.ee_tau, not args.no_confirm)
    print(json.dumps(result, indent=1, default=float))
    print(table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
