"""A live session's maneuvers flown again in process with the same noise (issue 15, 10-Hz link).

The SITL reseeds its sensor noise and turbulence at every excitation from
``SeedSequence([seed, n])`` (n = the excitation's number), so every live run of one seed flies
the same noise maneuver by maneuver, and the mean error of one seed's runs is one noise
realization, not a bias of the live path. This script reads a session journal (the gains each
maneuver flew), flies each sign-paired maneuver (2 on) on a fresh in-process SITL at those gains
with that maneuver's noise (``--seed``, excitation number = maneuver number), the excitation
starting ``--phase-s`` after a 100-ms tick of vehicle time (live: ~1 ms after the telemetry tick
that triggered the command), and identifies each maneuver from

- ``50Hz``: every sensor sample;
- ``10Hz``: the samples at the 100-ms multiples of vehicle time (a 10-Hz stream's);
- ``10Hz-pwm``: those, the stick quantized to the 1-us PWM step of RC_CHANNELS (25 deg / 500 us)
  as the live ground station receives it;

against the estimator-free truth at the maneuver's gains (:func:`groundtune.evaluation.targets.
truth_at`), next to the journal's own (live) estimates. Prints one JSON object, then a table.
Never asserts anything.

Usage::

    python bench/same_noise_flights.py RUN/journal.jsonl [--seed 3] [--phase-s 0.001]
        [--scenario paper_fr_pair]
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from groundtune.core.identify import identify
from groundtune.core.maneuvers import Window, WindowChecks, extract
from groundtune.core.record import SIGNAL_FIELDS, ShortPeriodRecord
from groundtune.core.signals import SignalSeries
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.targets import truth_at
from groundtune.evaluation.variants import Variant
from groundtune.protocol import session as ses
from groundtune.session.journal import read_journal
from groundtune.session.scenario import Scenario, load_scenario
from sitl_bridge.sim import Simulation

PWM_STEP_RAD = math.radians(25.0) / 500.0
VARIANTS = ("50Hz", "10Hz", "10Hz-pwm")


def _flown_gains(journal: str, names: tuple[str, ...], start: tuple[float, ...]
                 ) -> dict[int, tuple[float, ...]]:
    """Gains each maneuver flew, in ``names`` order (a write names only the gains it changes)."""
    flown: dict[int, tuple[float, ...]] = {}
    current = dict(zip(names, start, strict=True))
    for entry in read_journal(journal).entries:
        for c in entry.commands:
            if isinstance(c, ses.WriteGains) and c.maneuver is not None:
                current.update(dict(c.values))
                flown[c.maneuver] = tuple(current[n] for n in names)
    return flown


def _live_metrics(journal: str) -> dict[int, list[float]]:
    return {int(n["data"]["maneuver"]): list(n["data"]["metrics"])
            for n in read_journal(journal).notes if n.get("what") == "identification"}


def _records(sc: Scenario, gains: tuple[float, ...], seed: int, number: int, phase_s: float
             ) -> dict[str, ShortPeriodRecord]:
    exc = sc.excitation
    spec = sc.excitation_spec()
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    sim = Simulation(sim_config(sc, k_alpha=k_alpha, k_q=k_q), seed=seed)
    sim.start_recording()
    sim.advance(2.0 + phase_s)
    t_e = sim.time_s
    sim._excitations = number - 1  # noqa: SLF001 - the live maneuver's noise: [seed, number]
    sim.start_excitation(spec)
    sim.advance(spec.played_s + exc["tail_s"] + 0.5)
    samples = sim.stop_recording()
    t = np.array([s.t_s for s in samples])
    values = {n: np.array([getattr(s, n) for s in samples]) for n in SIGNAL_FIELDS}
    window = Window(t_e - exc["lead_s"], t_e + spec.played_s + exc["tail_s"])
    checks = WindowChecks(band_hz=sc.identify_options().band_hz)
    ten = np.abs(t * 10.0 - np.round(t * 10.0)) < 1e-6
    pwm = dict(values, eta_rad=np.round(values["eta_rad"] / PWM_STEP_RAD) * PWM_STEP_RAD)
    out = {}
    for name, keep, vals in (("50Hz", np.ones(t.size, bool), values), ("10Hz", ten, values),
                             ("10Hz-pwm", ten, pwm)):
        sig = {n: SignalSeries(t[keep], vals[n][keep]) for n in SIGNAL_FIELDS}
        res = extract(window, sig, v0_m_s=sim.trim.airspeed_m_s, checks=checks)
        assert res.record is not None, res.reasons
        out[name] = res.record
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("journal")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--phase-s", type=float, default=0.001)
    ap.add_argument("--scenario", default="paper_fr_pair")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    opts = sc.identify_options()
    live = _live_metrics(args.journal)
    start = sc.start_gains if sc.start_gains is not None else (0.0,) * len(sc.gain_names)
    rows = []
    for m, gains in sorted(_flown_gains(args.journal, sc.gain_names, start).items()):
        if m < 1:  # maneuver 1 plays one signal, not the pair
            continue
        truth = np.asarray(truth_at(Variant(sc), gains, None)[0])
        recs = _records(sc, gains, args.seed, m + 1, args.phase_s)
        err = {k: list(identify(r, opts).metrics.values / truth - 1.0) for k, r in recs.items()}
        if m in live:
            err["live"] = list(np.asarray(live[m]) / truth - 1.0)
        rows.append({"maneuver": m + 1, "gains": list(gains), "error": err})
    mean = {k: list(np.mean([r["error"][k] for r in rows if k in r["error"]], axis=0))
            for k in (*VARIANTS, "live") if any(k in r["error"] for r in rows)}
    print(json.dumps({"journal": args.journal, "seed": args.seed, "phase_s": args.phase_s,
                      "maneuvers": rows, "mean_error": mean}))
    print(f"{'maneuver':>8s} " + " ".join(f"{k + ' zeta/wn %':>20s}" for k in (*VARIANTS, "live")))
    for r in rows:
        cells = [" ".join(f"{100 * v:+6.2f}" for v in r["error"][k]) if k in r["error"] else ""
                 for k in (*VARIANTS, "live")]
        print(f"{r['maneuver']:>8d} " + " ".join(f"{c:>20s}" for c in cells))
    print(f"{'mean':>8s} " + " ".join(
        f"{' '.join(f'{100 * v:+6.2f}' for v in mean[k]) if k in mean else '':>20s}"
        for k in (*VARIANTS, "live")))


if __name__ == "__main__":
    main()
