"""The built-in SITL's log (``sitl.log`` of a run) keeps its status lines: it used to be empty
because only stderr went to the file while stdout was read and thrown away."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from groundtune.session.builtin_sitl import BuiltinSitl
from groundtune.session.scenario import SCENARIO_DIR

pytestmark = pytest.mark.integration


def test_sitl_log_holds_the_status_lines(tmp_path: Path) -> None:
    log = tmp_path / "sitl.log"
    with BuiltinSitl(SCENARIO_DIR / "paper_baseline.toml", speedup=20.0, log_path=log) as sitl:
        time.sleep(0.5)
        assert sitl.url.startswith("udpin:127.0.0.1:")
    text = log.read_text()
    assert "sitl_bridge listening" in text and "speedup=20" in text, text
    assert "wait_for_reader=1s" in text, text  # the built-in SITL waits for the ground station
    note = sitl.pacing_note()  # from its last line: how far it flew, how fast, how long it waited
    assert note is not None and note.startswith("built-in SITL: ") and "x real time" in note, (
        note, text)
