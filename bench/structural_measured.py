"""The structural prediction from the MEASURED response, re-closed at other gains (issue 14).

``bench/structural_width.py`` measures how well the loop structure predicts the change of the
metrics between two maneuvers' gains from a maneuver's identified LOES. This bench asks what
the identifier's own measured frequency response would predict instead. Per seed it takes a
session's maneuver-2 and maneuver-3 gains (k_i, k_j) from a Monte Carlo campaign's run records
(``groundtune montecarlo scenarios/paper_fr_pair.toml --out runs.jsonl``), flies one
sign-paired maneuver of ``paper_fr_pair`` at k_j from trim in the in-process SITL with that
seed, identifies it as the scenario does (the pooled pair's match,
:func:`groundtune.core.es_match.match_loes_pooled`; the delay searched over its whole window,
where a session starts it at the delay held from maneuver 1), and predicts ``d = gamma(k_j) -
gamma(k_i)`` four ways:

- ``poles``: the delayed loop's two slowest poles on the identified LOES (the strategy's);
- ``es``: that loop's ES match (:func:`groundtune.core.es_prediction.es_metrics`);
- ``reclose``: the identified LOES response (with its delay) re-closed at k_i,
  ``G / (1 - dF G)``, ES-matched;
- ``measured``: the match's transient-corrected measured response ``G_hat`` (q, a_z; alpha
  from them by the kinematics ``s alpha = q + (g / V) a_z``) re-closed the same way, and the
  change taken between the ES matches of ``G_hat`` and of the re-closed ``G_hat`` on the
  record's harmonics inside the band (the same per-point weights: each point's share of
  log-frequency);
- ``product``: what the strategy computes with ``structural_prediction = "measured"``: the
  scenario's identification of the maneuver (the delay started at the session's held one),
  its :attr:`~groundtune.core.identify_base.Identification.measured` response and
  :func:`groundtune.core.measured_reclose.measured_changes`.

Against the truth's change (:func:`groundtune.evaluation.targets.truth_at` at both gains) it
prints per way the median, rms and 90th percentile of ``(truth change - d) / |d|`` per metric.

Measured (2026-12-22, 40 sessions of a ``paper_fr_pair`` campaign, zeta median / rms / p90
|.|; omega_n the same):

=========  =========================  =========================  ==========================
way        seeds 1-40                 seeds 101-140              seeds 1-5, noise-free
=========  =========================  =========================  ==========================
poles      -14/18/26 %; -2/11/7 %     -16/19/25 %; -1/8/9 %      -16/18/24 %; -1/2/3 %
es         -14/18/26 %; -2/11/7 %     -16/19/25 %; -1/8/9 %      -16/18/24 %; -1/2/3 %
reclose    +1/4/6 %; +11/20/24 %      +1/4/6 %; +11/18/25 %      +2/2/2 %; +12/13/16 %
measured   -0/5/8 %; -1/8/13 %        -2/4/8 %; -0/8/10 %        -1/2/3 %; -0/0/1 %
=========  =========================  =========================  ==========================

Re-closing the measured response removes the structural bias of both metrics (noise-free
within 1 %: the exact loop algebra and the kinematic alpha hold; on the SITL's linearized
loop the same re-closure of the true response gives the truth's change to 1 %), at the price of
the sensor noise in the change (omega_n p90 10-13 % against 7-9 % for the poles). Wired as
``[strategy] structural_prediction = "measured"`` (:mod:`groundtune.core.measured_reclose`;
the identification carries the response, :attr:`Identification.measured`). ``product`` is
that code path; on the sessions of a ``structural_prediction=measured`` campaign (its maneuver-3
gains from the measured placement, so the changes are smaller: zeta -0.022 median) it gives the
``measured`` way's numbers to 1e-6 (2026-12-22, seeds 1-100: zeta -2 / 7 / 10 %, omega_n
-1 / 12 / 12 % median / rms / p90 against the poles' -13 / 43 / 26 %, -2 / 127 / 9 %; the
rms is dominated by a few pairs whose change is near 0).
Prints one JSON object, then a table. Never asserts anything. Usage::

    groundtune montecarlo scenarios/paper_fr_pair.toml --runs 100 --workers 1 --out runs.jsonl
    python bench/structural_measured.py runs.jsonl [--runs 40] [--noise-scale 1]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.structural_width import TERMS, summarise  # noqa: E402
from groundtune.commands.montecarlo import resolve_scenario  # noqa: E402
from groundtune.core.delayed_placement import delayed_metrics  # noqa: E402
from groundtune.core.es_match import MatchResult, match_loes_pooled  # noqa: E402
from groundtune.core.es_prediction import es_loes_fit, es_metrics  # noqa: E402
from groundtune.core.identify_fr import (  # noqa: E402
    identify_frequency_response_paired,
    match_options,
    record_responses,
)
from groundtune.core.measured_reclose import measured_changes  # noqa: E402
from groundtune.core.placement import LinearModel, feedback_row  # noqa: E402
from groundtune.core.sign_pair import split_sign_pair  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config, sim_gains  # noqa: E402
from groundtune.evaluation.targets import truth_at  # noqa: E402
from groundtune.evaluation.variants import Variant  # noqa: E402
from groundtune.session.scenario import Scenario  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402

G0_M_S2 = 9.80665
WAYS = ("poles", "es", "reclose", "measured", "product")
BAND_HZ = (0.2, 2.0)  # the scenario's band: the match's grid may hold a harmonic below it


def _match(sc: Scenario, gains: tuple[float, ...], seed: int, noise_scale: float
           ) -> MatchResult:
    """One sign-paired maneuver at ``gains`` from trim, matched as the identifier does."""
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    exc = sc.excitation
    sim = Simulation(sim_config(sc, k_alpha=k_alpha, k_q=k_q, noise_scale=noise_scale),
                     seed=seed)
    rec = fly_maneuver(sim, sc.excitation_spec(), lead_s=exc["lead_s"], tail_s=exc["tail_s"])
    opts = sc.identify_options()
    assert opts.sign_pair_s is not None
    frs = record_responses(split_sign_pair(rec, opts.sign_pair_s), opts)
    return match_loes_pooled(frs, match_options(opts, opts.tau_s))


def _product_change(sc: Scenario, gains: tuple[float, ...], seed: int, noise_scale: float,
                    held_tau_s: float, k_i: list[float]) -> np.ndarray:
    """The strategy's ``"measured"`` change from k_i to ``gains`` on one maneuver flown there,
    identified as the session does (the held delay as its start)."""
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    exc = sc.excitation
    sim = Simulation(sim_config(sc, k_alpha=k_alpha, k_q=k_q, noise_scale=noise_scale),
                     seed=seed)
    rec = fly_maneuver(sim, sc.excitation_spec(), lead_s=exc["lead_s"], tail_s=exc["tail_s"])
    ident = identify_frequency_response_paired(rec, sc.identify_options(held_tau_s))
    if ident.measured is None:
        raise SystemExit("the identification carries no measured response")
    start = np.concatenate((ident.loes.theta, [ident.delay.tau_s]))
    return np.asarray(measured_changes(ident.measured, TERMS, list(gains), [k_i], start)[0],
                      dtype=np.float64)


def _zeta_wn(p: np.ndarray) -> np.ndarray:
    wn = math.sqrt(float(p[0] * p[4] - p[1] * p[3]))
    return np.array([-float(p[0] + p[4]) / (2.0 * wn), wn])


def _measured_change(match: MatchResult, v0_m_s: float, k_j: list[float], k_i: list[float]
                     ) -> np.ndarray:
    band = (np.asarray(match.freq_hz) >= BAND_HZ[0] - 1e-9) & (np.asarray(match.freq_hz)
                                                              <= BAND_HZ[1] + 1e-9)
    omega = 2.0 * math.pi * np.asarray(match.freq_hz, dtype=np.float64)[band]
    s = 1j * omega
    col = {c: match.response[band, n] for n, c in enumerate(match.channels)}
    g = np.column_stack(((col["q"] + (G0_M_S2 / v0_m_s) * col["az"]) / s, col["q"]))
    df = feedback_row(TERMS, k_i, 2) - feedback_row(TERMS, k_j, 2)
    g_i = g / (1.0 - g @ df)[:, None]
    w = np.gradient(np.log(omega))  # each point's share of log-frequency
    start = np.concatenate((match.theta, [match.tau_s]))
    at_j, _ = es_loes_fit(omega, g, start, weights=w)
    at_i, _ = es_loes_fit(omega, g_i, at_j, weights=w)
    return np.asarray(_zeta_wn(at_j) - _zeta_wn(at_i), dtype=np.float64)


def pair_rows(records: list[dict[str, Any]], runs: int, noise_scale: float = 1.0
              ) -> dict[str, list[list[float]]]:
    """Per way, rows [d_zeta, d_wn, truth_zeta, truth_wn] over the seeds."""
    sc = resolve_scenario("paper_fr_pair")
    setup = Variant(sc)
    v0 = float(sc.flight["airspeed_m_s"])
    out: dict[str, list[list[float]]] = {w: [] for w in WAYS}
    for rec in records[:runs]:
        est = rec["estimates"]
        if len(est) < 3:
            continue
        k_i, k_j = list(est[1]["gains"]), list(est[2]["gains"])
        truth = (np.asarray(truth_at(setup, k_j, None)[0])
                 - np.asarray(truth_at(setup, k_i, None)[0]))
        match = _match(sc, tuple(k_j), int(rec["seed"]), noise_scale)
        th = match.theta
        model = LinearModel(np.array([[th[0], th[1]], [th[3], th[4]]]), np.array([th[2], th[5]]))
        tau = match.tau_s
        d = {"poles": delayed_metrics(model, TERMS, k_j, k_j, tau)
             - delayed_metrics(model, TERMS, k_j, k_i, tau),
             "es": es_metrics(model, TERMS, k_j, k_j, tau)
             - es_metrics(model, TERMS, k_j, k_i, tau),
             "reclose": es_metrics(model, TERMS, k_j, k_j, tau, loop="reclosed")
             - es_metrics(model, TERMS, k_j, k_i, tau, loop="reclosed"),
             "measured": _measured_change(match, v0, k_j, k_i),
             "product": _product_change(sc, tuple(k_j), int(rec["seed"]), noise_scale,
                                        float(rec["tau_s"]), k_i)}
        for way in WAYS:
            out[way].append([*d[way], *truth])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs_file", type=Path, help="a montecarlo --out JSONL file")
    parser.add_argument("--runs", type=int, default=40, help="sessions (seeds) to fly (40)")
    parser.add_argument("--noise-scale", type=float, default=1.0,
                        help="the SITL's sensor noise scale (1: the scenario's; 0: none)")
    args = parser.parse_args()
    records = [json.loads(line) for line in args.runs_file.read_text().splitlines()
               if line.strip()]
    table = {w: summarise(rows) for w, rows in
             pair_rows(records, args.runs, args.noise_scale).items()}
    print(json.dumps({"runs": args.runs, "noise_scale": args.noise_scale, "pair": "2->3",
                      "ways": table}))
    print(f"{'way':9} {'n':>4} {'d zeta':>8} {'d wn':>8}  rel err zeta med/rms/p90    "
          "rel err wn med/rms/p90")
    for way, s in table.items():
        z = [s[f][0] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        w = [s[f][1] for f in ("rel_error_median", "rel_error_rms", "rel_error_p90_abs")]
        dz, dw = s["median_change"]
        print(f"{way:9} {s['pairs']:4d} {dz:+8.4f} {dw:+8.4f}  "
              + " / ".join(f"{x:+.2f}" for x in z) + "       "
              + " / ".join(f"{x:+.2f}" for x in w))


if __name__ == "__main__":
    main()
