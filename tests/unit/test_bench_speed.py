"""Smoke test of the speed benchmarks (``python -m bench``): runs, prints strict JSON with the
expected keys and then a table. Never asserts any timing."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--quick", "--seeds", "1", "2", "--repeats", "2", "--sitl-seconds", "1.0",
        "--sitl-repeats", "2",
        "--strategy", "strategy.max_maneuvers=2"]
# The paper scenario's window: 1.5 s lead + 10 s multisine + 1.5 s tail, sensors at 50 Hz,
# harmonics k / 13 Hz inside the 0.2-2.0 Hz band.
WINDOW_S = 13.0
SAMPLES = int(WINDOW_S * 50.0) + 1
HARMONICS = sum(1 for k in range(1, 200) if 0.2 <= k / WINDOW_S <= 2.0 + 1e-12)


def _run(command: list[str]) -> tuple[dict[str, Any], str]:
    """Run the benchmark; return the JSON object and the text after it."""
    done = subprocess.run([sys.executable, *command, *TINY], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    decoder = json.JSONDecoder(parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    report, end = decoder.raw_decode(done.stdout)
    return report, done.stdout[end:]


@pytest.mark.slow
@pytest.mark.parametrize("command", [["-m", "bench"], ["bench/speed.py"]])
def test_prints_json_then_table(command: list[str]) -> None:
    report, rest = _run(command)
    assert set(report) >= {"identification", "session", "sitl", "environment", "stage_wall_s"}
    ide, ses, sit = report["identification"], report["session"], report["sitl"]
    assert (ide["window_s"], ide["samples"], ide["frequencies"]) == (WINDOW_S, SAMPLES,
                                                                     HARMONICS)
    assert ide["repeats"] == 2
    assert ide["identify_over_czt"] == pytest.approx(ide["identify_median_s"]
                                                     / ide["czt_median_s"])
    assert [r["seed"] for r in ses["runs"]] == [1, 2]
    for run in ses["runs"]:
        assert 1 <= run["maneuvers"] <= 2 + 2 * 2  # budget 2, at most max_rejects=2 retries each
        assert run["flight_s"] == pytest.approx(WINDOW_S * run["maneuvers"])
        assert run["vehicle_s"] >= run["flight_s"]
    assert ses["fly_real_time_factor"] == pytest.approx(ses["flight_s"] / ses["fly_wall_s"])
    assert ses["vehicle_real_time_factor"] == pytest.approx(ses["vehicle_s"]
                                                            / ses["session_wall_s"])
    assert set(sit["real_time_factor"]) == {"sitl_6dof", "sitl_6dof_turbulence",
                                            "sitl_6dof_pure_python", "numpy_rk4_2state"}
    assert sit["sensor_rate_hz"] == 50.0 and sit["simulated_s"] == 1.0
    assert all(len(v) == 2 for v in sit["samples"].values())
    assert all(math.isfinite(v) and v > 0 for v in sit["real_time_factor"].values())
    lines = [ln for ln in rest.splitlines() if ln.strip()]
    assert lines[0].split()[0] == "benchmark"
    assert any(ln.startswith("identify, 13-s window") for ln in lines)
    assert sum(ln.startswith("SITL RTF") for ln in lines) == 3


def test_bad_scenario_is_named() -> None:
    done = subprocess.run([sys.executable, "-m", "bench", "--scenario", "no_such_case"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2
    assert "no_such_case" in done.stderr and "Traceback" not in done.stderr
