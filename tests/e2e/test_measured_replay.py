"""End to end: a live session of the quick start with ``structural_prediction = "measured"``
journals the measured responses, and its journal replays to the same commands.

The quick start (``paper_fr_pair``, frequency response, sign pairs, the structural mode) flies
against the built-in SITL over MAVLink on loopback with the measured re-close; the journal's
estimates must carry the identifier's measured response, and feeding its events to a new
session machine built from its header must give every command it recorded.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from groundtune.session.app import TuneOptions, run_tune
from groundtune.session.journal import config_from_header, read_journal, replay_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]


def test_a_measured_session_journals_its_responses_and_replays(tmp_path: Path) -> None:
    text = (SCENARIO_DIR / "paper_fr_pair.toml").read_text(encoding="utf-8")
    text = text.replace("max_maneuvers = 12", "max_maneuvers = 4")
    if "structural_prediction" not in text:  # the quick start ships it since 2026-12-22
        text = text.replace('name = "model_based"',
                            'name = "model_based"\nstructural_prediction = "measured"')
    path = tmp_path / "measured.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    strategy = scenario.tuner_config().strategy
    assert getattr(strategy, "structural_prediction", None) == "measured"
    out = tmp_path / "run"
    run_tune(TuneOptions(scenario=scenario, scenario_path=path, out_dir=out, speedup=5.0,
                         seed=3), progress=lambda _line: None)
    journal = read_journal(out / "journal.jsonl")
    ready = [e.event for e in journal.entries if type(e.event).__name__ == "EstimateReady"]
    assert len(ready) >= 2, len(ready)
    assert all(ev.observation.response is not None for ev in ready)
    # the structural mode's decisions came from the re-closed response (their notes say so)
    assert "measured response re-closed" in (out / "journal.jsonl").read_text(encoding="utf-8")
    report = replay_journal(journal, config_from_header(journal.header))
    assert report.identical and report.matched == len(journal.entries)
