"""bench/loes_vs_excitation.py runs, prints strict JSON and a table, and each row is what it says:
the identifier's noise-free limit for that maneuver, recomputed here from the scenario without
the bench's code; the amplitude moves it (a nonlinear airframe), and the bench's maneuvers are
the ones it names."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from groundtune.evaluation.estimator_limit import estimator_limit
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.scenario import builtin_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.integration
def test_each_row_is_the_noise_free_limit_of_its_maneuver() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "loes_vs_excitation.py")],
                         capture_output=True, text=True, check=True, timeout=300).stdout
    lines = out.splitlines()
    data = json.loads(lines[0])
    rows = {r["maneuver"]: r for r in data["rows"]}
    assert "change" in lines[2] and len(lines) == 3 + len(rows)  # then the table, a row each
    sc = builtin_scenario(data["scenario"])
    ka, kq = data["gains"]
    exc, spec = sc.excitation, sc.excitation_spec()
    kw = {"config": sim_config(sc), "lead_s": exc["lead_s"], "tail_s": exc["tail_s"]}
    start = sc.start_gains or (0.0, 0.0)
    tau = estimator_limit(*start, excitation=spec, options=sc.identify_options(None), **kw).tau_s
    opts = sc.identify_options(tau)  # held as the strategy holds it
    cases = {"scenario maneuver": spec,
             "amplitude 2 deg": replace(spec, amplitude_rad=math.radians(2.0)),
             "duration 6 s": replace(spec, duration_s=6.0)}
    for label, maneuver in cases.items():
        lim = estimator_limit(ka, kq, excitation=maneuver, options=opts, **kw)
        got = rows[label]
        assert (got["zeta"], got["omega_n_rad_s"]) == pytest.approx(lim.metrics, rel=1e-9), label
    ref, big = rows["scenario maneuver"], rows["amplitude 2 deg"]
    assert big["zeta_change"] == pytest.approx(big["zeta"] / ref["zeta"] - 1.0, rel=1e-12)
    assert abs(big["zeta_change"]) > 0.005  # the dependence on the maneuver is real
