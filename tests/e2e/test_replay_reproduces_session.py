"""End to end: replaying a live session's flight.tlog reproduces the journal's estimates.

A short session (three maneuvers at most of the paper case, model-based strategy, the scenario's
frequency-response identifier) flies against the built-in SITL over real MAVLink on loopback;
``groundtune replay`` then reads the flight.tlog it recorded, takes its settings, windows and held
delays from the journal beside it, and must return every maneuver's estimates (delay, θ, γ)
equal to the journal's within 1e-9 relative. The same with the equation-error method.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

REL = 1e-9


def _short_session(tmp: Path, method: str) -> Path:
    text = (SCENARIO_DIR / "paper_model_based.toml").read_text(encoding="utf-8")
    text = text.replace("max_maneuvers = 12", "max_maneuvers = 3")
    text = text.replace('metric_set = "zeta_wn"', f'metric_set = "zeta_wn"\nmethod = "{method}"')
    path = tmp / f"short_{method}.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.strategy["max_maneuvers"] == 3
    assert scenario.identification["method"] == method
    out = tmp / method
    run_tune(TuneOptions(scenario=scenario, scenario_path=path, out_dir=out, speedup=5.0,
                         seed=3), progress=lambda _line: None)
    return out


def _notes(run: Path) -> list[dict[str, Any]]:
    return [n["data"] for n in read_journal(run / "journal.jsonl").notes
            if n.get("what") == "identification"]


def _close(a: Any, b: Any) -> bool:
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= REL * np.maximum(np.abs(y),
                                                                                1e-12)))


@pytest.mark.parametrize("method", ["frequency_response", "equation_error"])
def test_replay_of_the_session_tlog_equals_the_journal(tmp_path: Path, method: str) -> None:
    run = _short_session(tmp_path, method)
    notes = _notes(run)
    assert len(notes) >= 2, notes
    proc = subprocess.run([sys.executable, "-m", "groundtune", "replay",
                           str(run / "flight.tlog"), "--json"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["settings"]["method"] == method and doc["settings"]["journal"], doc["settings"]
    replayed = [m for m in doc["maneuvers"] if m["ok"]]
    assert len(replayed) == len(notes), (len(replayed), len(notes))
    for note, m in zip(notes, replayed, strict=True):
        ident = m["identification"]
        got = {"tau_s": ident["tau_s"], "theta": ident["theta"], "metrics": ident["gamma"]}
        for key in ("tau_s", "theta", "metrics"):
            assert _close(got[key], note[key]), (key, got[key], note[key])
