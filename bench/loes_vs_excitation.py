"""How much the tuned quantity itself moves with the maneuver: the noise-free LOES metrics.

The estimator limit (the identifier's noise-free limit, ``groundtune.evaluation.estimator_limit``;
not the truth, which does not depend on the maneuver) at fixed gains, for the scenario's maneuver
and for variants of its amplitude, duration and lead/tail. The closed-loop Ultra Stick 120 is not
a 2-state system, so its equivalent (ζ, ωn) depends on how it is excited; this is why the
strategies keep one maneuver design for the whole session (issue 9, item 4).

Prints JSON and a table. Run: ``.venv/bin/python bench/loes_vs_excitation.py [--scenario NAME]
[--gains KA KQ]`` (default: the paper scenario at its target gains).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from typing import Any

from groundtune.evaluation.estimator_limit import estimator_limit as truth
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.scenario import builtin_scenario, load_scenario

PAPER_TARGET_GAINS = (-0.157, 0.0679)  # truth oracle: zeta 0.700, omega_n 5.00 rad/s


def variants(sc: Any) -> list[tuple[str, Any, float, float]]:
    """(label, excitation spec, lead, tail) of the scenario's maneuver and its variants."""
    spec, exc = sc.excitation_spec(), sc.excitation
    lead, tail = exc["lead_s"], exc["tail_s"]
    out = [("scenario maneuver", spec, lead, tail)]
    for amp in (0.5, 1.5, 2.0):
        out.append((f"amplitude {amp:g} deg", replace(spec, amplitude_rad=math.radians(amp)),
                    lead, tail))
    for dur in (6.0, 8.0, 12.0):
        out.append((f"duration {dur:g} s", replace(spec, duration_s=dur), lead, tail))
    out.append(("lead/tail 0.5 s", spec, 0.5, 0.5))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_baseline")
    ap.add_argument("--gains", nargs=2, type=float, default=PAPER_TARGET_GAINS)
    args = ap.parse_args(argv)
    sc = (load_scenario(args.scenario) if args.scenario.endswith(".toml")
          else builtin_scenario(args.scenario))
    # the delay the strategy holds: the estimator's noise-free maneuver-1 delay at the start
    # gains (the estimator-free truth's own delay is another quantity)
    exc, start = sc.excitation, sc.start_gains or (0.0, 0.0)
    tau = truth(*start, config=sim_config(sc), excitation=sc.excitation_spec(),
                options=sc.identify_options(None), lead_s=exc["lead_s"],
                tail_s=exc["tail_s"]).tau_s
    rows = []
    for label, spec, lead, tail in variants(sc):
        t = truth(args.gains[0], args.gains[1], config=sim_config(sc), excitation=spec,
                  options=sc.identify_options(tau), lead_s=lead, tail_s=tail)
        rows.append({"maneuver": label, "zeta": t.zeta, "omega_n_rad_s": t.omega_n})
    ref = rows[0]
    for r in rows:
        r["zeta_change"] = r["zeta"] / ref["zeta"] - 1.0
        r["omega_n_change"] = r["omega_n_rad_s"] / ref["omega_n_rad_s"] - 1.0
    print(json.dumps({"scenario": sc.name, "gains": list(args.gains), "rows": rows}))
    print(f"\n{'maneuver':<22}{'zeta':>9}{'change':>9}{'omega_n':>10}{'change':>9}")
    for r in rows:
        print(f"{r['maneuver']:<22}{r['zeta']:>9.4f}{100 * r['zeta_change']:>+8.2f}%"
              f"{r['omega_n_rad_s']:>10.4f}{100 * r['omega_n_change']:>+8.2f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
