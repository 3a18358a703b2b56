"""Maneuver 1's bias against the pre-roll's length (issue 14): which pre-roll reads the open
loop honestly within the unrolled maneuver's 13 s.

Each row flies the quick start's maneuver 1 (one 1° multisine record at the start gains) on the
noise-free SITL with a periodic pre-roll of ``preroll_s`` after a quiet lead of ``--lead`` (the
scenario's ``preroll_lead_s``), identifies it as the session does (the response on exactly the
period) and prints zeta and omega_n against the truth. Beside them the pre-roll's stick
integral and its *mismatch*: the integral minus ``-mean_t integral_0^t u`` over the period, the
value a slowly-moving state driven by the stick (the airspeed, the phugoid: much slower than
one period's lines) holds at the period's start in periodic steady state. A pre-roll with a
small mismatch starts the slow states where the periodic multisine keeps them; the period's
response then has no slow transient, which the short-period LOES cannot fit. No pre-roll
(mismatch 0.143 deg s for the quick start's multisine) reads zeta -2.0 %.

Run: ``.venv/bin/python bench/preroll_length.py [--lead 0.5] [--gains open|paper|...]
[--max 3.0]`` (about 30 s).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.invariance import BAND, GAIN_POINTS  # noqa: E402
from groundtune.core.excitation import ExcitationSpec, generate  # noqa: E402
from groundtune.core.identify import identify  # noqa: E402
from groundtune.session.scenario import load_scenario  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_fr_pair.toml"


def slow_state_mismatch(spec: ExcitationSpec, preroll_s: float, dt_s: float = 0.02
                        ) -> tuple[float, float]:
    """(the pre-roll's stick integral, its mismatch) [rad s] for the multisine ``spec`` (one
    period: its own ``preroll_s`` and sign pair ignored): the integral of the period's last
    ``preroll_s`` and that integral minus ``-mean_t integral_0^t u dt`` over the period."""
    u = np.asarray(generate(replace(spec, preroll_s=0.0, sign_pair_gap_s=0.0), dt_s).u_rad)
    ideal = -float(np.mean(np.cumsum(u) * dt_s))
    m = int(round(preroll_s / dt_s))
    integral = float(np.sum(u[u.size - 1 - m:u.size - 1]) * dt_s) if m else 0.0
    return integral, integral - ideal


def errors_pct(preroll_s: float, lead_s: float, gains: tuple[float, float]
               ) -> tuple[float, float]:
    """Maneuver 1 with this pre-roll and lead on the noise-free SITL: (zeta, omega_n) error
    against the truth [%]."""
    from sitl_bridge.config import SimConfig
    from sitl_bridge.sim import Simulation, fly_maneuver
    from sitl_bridge.truth import truth

    sc = load_scenario(SCENARIO)
    plan = replace(sc.excitation_plan(), preroll_s=preroll_s,
                   preroll_lead_s=lead_s if preroll_s > 0.0 else None).for_maneuver(0)
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec("multisine", plan.amplitude_rad, plan.duration_s, plan.f_min_hz,
                          plan.f_max_hz, preroll_s=plan.spec_preroll_s)
    rec = fly_maneuver(Simulation(cfg), spec, lead_s=plan.lead_s, tail_s=plan.tail_s)
    zeta, wn = identify(rec, sc.identify_options(flown=plan)).metrics.values
    ref = truth(gains[0], gains[1], band_hz=BAND)
    return 100.0 * (zeta / ref.zeta - 1.0), 100.0 * (wn / ref.omega_n - 1.0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lead", type=float, default=0.5, help="quiet lead before the "
                        "pre-roll [s] (preroll_lead_s; 0.5)")
    parser.add_argument("--gains", default="open", choices=sorted(GAIN_POINTS))
    parser.add_argument("--max", type=float, default=3.0, help="longest pre-roll [s] (3)")
    args = parser.parse_args(argv)
    sc = load_scenario(SCENARIO)
    spec = sc.excitation_spec()
    gains = GAIN_POINTS[args.gains]
    print(f"maneuver 1 of {SCENARIO.name}, noise-free, gains {args.gains} {gains}, quiet lead "
          f"{args.lead:g} s (none without a pre-roll: lead_s)")
    print(f"{'pre-roll s':>10} {'window s':>9} {'integral':>9} {'mismatch':>9} "
          f"{'zeta %':>8} {'omega_n %':>9}")
    plan = sc.excitation_plan()
    for pre in [0.0, *np.round(np.arange(0.2, args.max + 1e-9, 0.1), 2)]:
        integral, mismatch = slow_state_mismatch(spec, float(pre))
        flown = replace(plan, preroll_s=float(pre),
                        preroll_lead_s=args.lead if pre > 0 else None).for_maneuver(0)
        z, w = errors_pct(float(pre), args.lead, gains)
        print(f"{pre:10.1f} {flown.window_s:9.1f} {math.degrees(integral):+9.3f} "
              f"{math.degrees(mismatch):+9.3f} {z:+8.2f} {w:+9.2f}", flush=True)
    print("integral, mismatch: deg s (the pre-roll's stick integral, and that minus the "
          "periodic steady state's slow-state value)")


if __name__ == "__main__":
    main()
