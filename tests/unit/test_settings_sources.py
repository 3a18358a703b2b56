"""One source of identification settings: the truth reads a session journal's scenario too.

``python -m sitl_bridge truth --journal J`` takes band, condition and start gains from the
scenario table in the journal's header (the one the session flew), exactly as ``--scenario`` on
the same file would; ``identify``/``replay`` read the same header (tests/unit/test_identify_cli.py,
tests/e2e/test_replay_reproduces_session.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from groundtune.session.journal import JournalWriter, journal_header
from groundtune.session.scenario import load_scenario
from sitl_bridge.cli import main as sitl_main

ROOT = Path(__file__).resolve().parents[2]


def _truth(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:  # type: ignore[type-arg]
    sitl_main(["truth", "--json", *argv])
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_truth_from_a_journal_equals_truth_from_its_scenario(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (ROOT / "scenarios" / "paper_baseline.toml").read_text()
    path = tmp_path / "odd.toml"
    path.write_text(text.replace("band_hz = [0.2, 2.0]", "band_hz = [0.3, 1.8]")
                    .replace("start = 0.0\nmin = -0.5", "start = -0.05\nmin = -0.5"))
    journal = tmp_path / "journal.jsonl"
    with JournalWriter(journal, journal_header(load_scenario(path))):
        pass
    from_file = _truth(capsys, "--scenario", str(path))
    from_journal = _truth(capsys, "--journal", str(journal))
    assert from_journal["band_hz"] == [0.3, 1.8] and from_journal["gains"]["SAS_KALPHA"] == -0.05
    assert from_journal["truth"] == from_file["truth"]
    assert "journal" in from_journal["source"] and from_journal["method"].startswith(
        "equivalent-system match")
