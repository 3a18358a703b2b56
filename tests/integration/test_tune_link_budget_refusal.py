"""``groundtune tune --link-budget`` too small for the built-in SITL's 20x clock: exit 2, saying
which budget (or clock) would carry the identification's telemetry, before anything is started
or written (no run folder is left)."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundtune.cli import main

pytestmark = [pytest.mark.integration]


def test_a_budget_below_the_minimum_is_refused_with_what_would_do(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["tune", "--scenario", "paper_model_based", "--link-budget", "40000",
                   "--out", str(tmp_path / "run"), "--no-rrd"])
    out, err = capsys.readouterr()
    assert status == 2, err
    assert "link budget 40000 bit/s" in err and "cannot carry" in err, err
    assert "--link-budget 4" in err and "--speedup 1." in err, err  # 432712 bit/s; 1.8x
    assert not (tmp_path / "run").exists()
    assert "starting the built-in SITL" not in out, out
