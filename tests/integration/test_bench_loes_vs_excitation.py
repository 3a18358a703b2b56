"""bench/loes_vs_excitation.py runs and prints strict JSON: the reference row is the scenario's
maneuver at the target gains (the truth oracle there: zeta 0.70, omega_n 5.0 rad/s) and the other
maneuvers move the noise-free LOES (the reason the strategies keep one maneuver design)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.integration
def test_the_excitation_moves_the_noise_free_loes() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "loes_vs_excitation.py")],
                         capture_output=True, text=True, check=True, timeout=300).stdout
    data = json.loads(out.splitlines()[0])
    rows = {r["maneuver"]: r for r in data["rows"]}
    ref = rows["scenario maneuver"]
    assert abs(ref["zeta"] - 0.70) < 0.01 and abs(ref["omega_n_rad_s"] - 5.0) < 0.05
    assert ref["zeta_change"] == 0.0 and ref["omega_n_change"] == 0.0
    assert abs(rows["amplitude 2 deg"]["zeta_change"]) > 0.005  # the dependence is real
    assert "change" in out.splitlines()[2]  # then the table
