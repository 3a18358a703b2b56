"""The scenario's [sitl] table is checked where the simulator runs: the SITL process refuses an
unknown key with one line naming it, and the built-in SITL passes that line on."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from groundtune.errors import LinkError
from groundtune.session.builtin_sitl import BuiltinSitl
from groundtune.session.scenario import SCENARIO_DIR, load_scenario

pytestmark = pytest.mark.integration


@pytest.fixture
def bad_scenario(tmp_path: Path) -> Path:
    text = (SCENARIO_DIR / "paper_baseline.toml").read_text(encoding="utf-8")
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("[sitl]", "[sitl]\nfcs_rate = 50.0", 1), encoding="utf-8")
    load_scenario(path)  # the ground station's loader keeps [sitl] as data: it loads
    return path


def test_the_sitl_process_refuses_an_unknown_sitl_key(bad_scenario: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "sitl_bridge", "serve", "--scenario",
                          str(bad_scenario), "--udp", "127.0.0.1:9", "--headless"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines()[-1].startswith(
        "sitl_bridge: error: bad.toml: unknown key 'fcs_rate' in [sitl]; valid keys: ")
    assert "Traceback" not in res.stderr


def test_the_builtin_sitl_names_the_key(bad_scenario: Path) -> None:
    with pytest.raises(LinkError, match=r"did not start .*unknown key 'fcs_rate' in \[sitl\]"):
        BuiltinSitl(bad_scenario).start()
