"""End to end: a live session of ``scenarios/paper_fr_pair.toml`` (sign-paired maneuvers) over
real MAVLink on loopback against the built-in SITL, with the excitation played onboard
(MAV_CMD_USER_1 param6 = the gap) and streamed by the ground station (MANUAL_CONTROL). Onboard the
scenario's ``sign_pair_from = 2`` holds: maneuver 1 plays the multisine once (a 13-s window,
param6 = 0) and maneuver 2 is a pair; streamed (``sign_pair_from = 1``) every maneuver is a pair.
A pair's window holds both halves (26 s), the stick the vehicle reports in its second half is the
first half negated, and the first pair's estimate is within 2 % of the truth at its gains
(onboard maneuver 1, one record, within 3 %: its documented even-order bias is about -2 % in
zeta).

The streamed case runs at 2x, not 5x. At 5x on a loaded machine the stick the vehicle flew was
held 0.25 s at a time (a live estimate ran while streaming; one frame per 10-ms receive), which
breaks the pair's symmetry: maneuver 1's zeta read -1.4 % on average (13 runs; the CI run of
2026-12-22 failed at -2.09 %) where the onboard pair reads +0.7 % (6 seeds). With frames at 50 Hz
of vehicle time and no live estimate while streaming, 2x read -0.3..+0.8 % (4 seeds) and 5x still
-0.8 % on average (6 seeds, no stall found; README). A streamed maneuver whose stick stayed off
the plan (groundtune.core.stick_fidelity) is flown again, so a window may repeat."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.targets import truth_at
from groundtune.evaluation.variants import Variant
from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.journal import Journal, read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.truth import truth
from tests.tlog_stick import stick_and_texts

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]


def _session(tmp: Path, source: str) -> tuple[Path, Path]:
    speedup = 2.0 if source == "gcs" else 5.0  # see the module docstring
    text = (SCENARIO_DIR / "paper_fr_pair.toml").read_text(encoding="utf-8")
    text = text.replace("max_maneuvers = 12", "max_maneuvers = 2")
    text = text.replace('source = "onboard"', f'source = "{source}"')
    if source == "gcs":  # the streamed stick plays the scenario's one signal
        text = text.replace("sign_pair_from = 2", "sign_pair_from = 1")
    path = tmp / f"pair_{source}.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp / source
    run_tune(TuneOptions(scenario=load_scenario(path), scenario_path=path, out_dir=out,
                         speedup=speedup, seed=3), progress=lambda _line: None)
    return path, out


@pytest.mark.parametrize("source", ["onboard", "gcs"])
def test_live_session_flies_and_identifies_sign_pairs(tmp_path: Path, source: str) -> None:
    path, run = _session(tmp_path, source)
    scenario = load_scenario(path)
    journal = read_journal(run / "journal.jsonl")
    windows = [(c.start_s, c.end_s) for e in journal.entries for c in e.commands
               if type(c).__name__ == "Identify"]
    notes = [n["data"] for n in journal.notes if n.get("what") == "identification"]
    assert len(notes) == 2 and len(windows) >= 2, windows  # a streamed one may be flown again
    single = source == "onboard"
    assert scenario.excitation["sign_pair_from"] == (2 if single else 1)
    lengths = [t1 - t0 for t0, t1 in windows]
    assert lengths == pytest.approx([13.0 if single else 26.0, 26.0], abs=0.3)  # 1.5+10+3+10+1.5
    t, stick, texts = stick_and_texts(run / "flight.tlog")
    if single:
        first_cmd = [x for x in texts if x.startswith("EXC 1:")]
        second_cmd = [x for x in texts if x.startswith("EXC 2:")]
        assert first_cmd and not any("pair gap" in x for x in first_cmd), texts
        assert second_cmd and all("pair gap 3s" in x for x in second_cmd), texts
    start = windows[1][0] + 1.5  # the excitation starts lead_s into the window
    grid = np.arange(0.0, 10.0, 0.02)
    first = np.interp(start + grid, t, stick)
    second = np.interp(start + 13.0 + grid, t, stick)
    assert np.std(first) > 5.0  # the stick moved (1 deg of 25 = 20 us peak)
    assert np.corrcoef(first, second)[0, 1] < -0.9
    fidelity = [n["data"] for n in journal.notes if n.get("what") == "stick_fidelity"]
    if single:
        assert not fidelity  # nothing streamed
    else:  # each streamed maneuver's stick was compared with its plan
        assert len(fidelity) == len(windows), fidelity  # every streamed window was judged
        assert {f["maneuver"] for f in fidelity} == {0, 1}, fidelity
        assert all(0.0 <= f["lag_s"] <= 0.5 and 0.0 < f["relative_rms"] < 1.0 for f in fidelity)
        assert sum(f["faithful"] for f in fidelity) == 2, fidelity  # only those identified
    flown = scenario.excitation_plan().for_maneuver(0)
    spec = dataclasses.replace(scenario.excitation_spec(), sign_pair_gap_s=flown.sign_pair_gap_s)
    ref = truth(0.0, 0.0, config=sim_config(scenario), excitation=spec,
                options=scenario.identify_options(None, flown))
    got = np.asarray(notes[0]["metrics"]) / np.array([ref.zeta, ref.omega_n]) - 1.0
    # One record (onboard maneuver 1) carries the airframe's even-order response: zeta -2.0 %,
    # omega_n -0.9 % on average (the scenario's comment); it read -2.07 % zeta once in a loaded
    # clean-clone suite run (2026-12-22). A pair cancels it: 2 % there.
    assert np.max(np.abs(got)) < (0.03 if single else 0.02), got
    pair = np.asarray(notes[1]["metrics"]) / np.asarray(
        truth_at(Variant(scenario), _gains_of(journal, 1), None)[0]) - 1.0
    assert np.max(np.abs(pair)) < 0.02, pair


def _gains_of(journal: Journal, maneuver: int) -> tuple[float, ...]:
    """The gains the journal wrote before ``maneuver``."""
    writes = [c for e in journal.entries for c in e.commands
              if type(c).__name__ == "WriteGains" and c.maneuver == maneuver]
    assert writes, maneuver
    return tuple(float(v) for _, v in writes[-1].values)


def test_replay_of_the_session_with_an_unpaired_first_maneuver_equals_the_journal(
        tmp_path: Path) -> None:
    """``groundtune replay`` cuts each window as that maneuver flew it (maneuver 1 one record,
    maneuver 2 a pair: the journal's Identify carries the plan) and reproduces the estimates."""
    _path, run = _session(tmp_path, "onboard")
    notes = [n["data"] for n in read_journal(run / "journal.jsonl").notes
             if n.get("what") == "identification"]
    assert len(notes) == 2, notes
    proc = subprocess.run([sys.executable, "-m", "groundtune", "replay",
                           str(run / "flight.tlog"), "--json"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    replayed = [m for m in json.loads(proc.stdout)["maneuvers"] if m["ok"]]
    assert len(replayed) == 2, replayed
    for note, m in zip(notes, replayed, strict=True):
        got = np.asarray(m["identification"]["gamma"], dtype=np.float64)
        want = np.asarray(note["metrics"], dtype=np.float64)
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want)), (got, want)
