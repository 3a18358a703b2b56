"""Make examples/shortperiod_example.csv and its known truth (.truth.json).

A linear short-period LOES with known theta and delay (the paper's open-loop Ultra Stick 120
short period: zeta = 0.80, omega_n = 7.3 rad/s, tau = 0.049 s, V0 = 80 ft/s) driven by a 10-s
multisine stick (0.1-2 Hz, 2 deg peak, 1 s lead and tail), simulated exactly for an input
linear between samples of a 1 ms grid (no zero-order-hold delay), sampled at 50 Hz, with seeded
white sensor noise at the Ultra Stick 120 levels (alpha 0.15 deg, q 0.4 deg/s, az 0.03 g,
elevator 0.1 deg). ``groundtune identify --json`` on the file should contain the truth in its
+-2 sigma bands.

Seed: the first seed from 1 up whose identification (default options) lies within +-1.5 sigma of
the truth for every reported quantity, so that the shipped demonstration is not an edge draw that
a small legitimate change of the identifier would push over 2 sigma. This selection is recorded in
the truth file (``seed_rule``); the honest coverage statistics are those of
``bench/identification_coverage.py``, not of this one file.

Run: ``.venv/bin/python scripts/make_example.py`` (deterministic; rewrites both files).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import identify
from groundtune.core.loes import THETA_NAMES
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from groundtune.session.csvio import write_record

ROOT = Path(__file__).resolve().parents[1]
THETA = np.array([-4.0, 0.98, -0.3, -23.03, -7.68, -60.0])
TAU_S = 0.049
V0_M_S = 24.384
FIRST_SEED = 1
SELECTION_SIGMA = 1.5
SPEC = ExcitationSpec("multisine", float(np.deg2rad(2.0)), 10.0, 0.1, 2.0)


def _within(record: ShortPeriodRecord, limit_sigma: float) -> bool:
    """Whether theta, tau and gamma identified from the record are within the limit."""
    result = identify(record)
    est = np.concatenate([result.loes.theta, [result.delay.tau_s], result.metrics.values])
    se = np.concatenate(
        [
            np.sqrt(np.diag(result.loes.cov)),
            [result.delay.se_s],
            np.sqrt(np.diag(result.metrics.cov)),
        ]
    )
    true = np.concatenate([THETA, [TAU_S], zeta_omega_n(THETA)])
    return bool(np.all(np.abs(est - true) <= limit_sigma * se))


def main() -> None:
    clean = simulate_loes(THETA, TAU_S, generate(SPEC, 0.001), dt_s=0.02, v0_m_s=V0_M_S)
    noise = NoiseLevels()
    seed = FIRST_SEED
    record = add_noise(clean, noise, np.random.default_rng(seed))
    while not _within(record, SELECTION_SIGMA):
        seed += 1
        record = add_noise(clean, noise, np.random.default_rng(seed))
    csv_path = ROOT / "examples" / "shortperiod_example.csv"
    write_record(
        csv_path,
        record,
        comments=[
            "synthetic short-period maneuver made by scripts/make_example.py",
            "truth in shortperiod_example.truth.json; units: t s, alpha rad, q rad/s, az g "
            "(body z, down positive), eta rad, delta rad",
        ],
    )
    truth = {
        "theta_names": list(THETA_NAMES),
        "theta": THETA.tolist(),
        "tau_s": TAU_S,
        "gamma_names": ["zeta", "omega_n_rad_s"],
        "gamma": zeta_omega_n(THETA).tolist(),
        "v0_m_s": V0_M_S,
        "excitation": asdict(SPEC),
        "noise_sigma": asdict(noise),
        "seed": seed,
        "seed_rule": f"first seed >= {FIRST_SEED} with every estimate within "
        f"+-{SELECTION_SIGMA} sigma of the truth (default options)",
        "dt_s": 0.02,
        "lead_s": 1.0,
        "tail_s": 1.0,
        "made_by": "scripts/make_example.py",
    }
    truth_path = ROOT / "examples" / "shortperiod_example.truth.json"
    truth_path.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    print(
        f"wrote {csv_path.relative_to(ROOT)} ({record.t_s.size} samples) and "
        f"{truth_path.relative_to(ROOT)}"
    )


if __name__ == "__main__":
    main()
