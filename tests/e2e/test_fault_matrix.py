"""The fault matrix, reduced: every fault and every phase at least once, each a real session.

Each cell is one session of the quick start's scenario (``paper_fr_pair``) through the fault
relay (``bench/faults.py``: SITL server in this process with non-zero pre-session gains,
:class:`groundtune.session.app.LiveDriver` over real MAVLink at 10x). The harness stops a
session that survived its fault after one more estimate, so each cell ends in a restore, which
is then checked against the simulation's true gains. The verdict of a cell is computed from
the truth, the journal and the tlog (see ``bench/faults.py``), never from what the session says
about itself.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from groundtune.protocol import session as ses
from groundtune.session.journal import read_journal

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

BENCH = Path(__file__).resolve().parents[2] / "bench" / "faults.py"


def _load_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_faults", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


faults = _load_bench()

# (fault, phase): each fault once, each phase at least once; the delay in a maneuver and the
# duplicates over a write cover two driver fixes (ack after the excitation began, a duplicated
# excitation command denied as already running); the restart, the vehicle-restart detection.
CELLS = [
    ("drop20", "during_write"),
    ("delay", "during_maneuver"),
    ("duplicate", "during_write"),
    ("reorder", "before_maneuver"),
    ("corrupt", "during_revert"),
    ("cut", "during_revert"),
    ("cut", "during_maneuver"),
    ("restart", "before_maneuver"),
]


@pytest.mark.parametrize("fault, phase", CELLS)
def test_a_fault_ends_completed_or_in_a_confirmed_restore(fault: str, phase: str,
                                                          tmp_path: Path) -> None:
    # the harness's wall limit bounds the test's time; a loaded machine (load 4-6, 2026-12-22)
    # took 93 s for a cell that continues, so 60 s cut a working session short
    spec = faults.CellSpec(fault, phase, stop_after=1, max_wall_s=180.0)
    res = faults.run_cell(spec, tmp_path)
    detail = f"{res.outcome}: {res.state} ({res.reason}); problems {res.problems}"
    assert res.triggered, detail
    assert res.outcome in faults.OK_OUTCOMES, detail
    assert not res.problems, detail
    if res.outcome == faults.SAFE_STOP:
        assert res.vehicle_gains == pytest.approx(faults.PRE_SESSION, abs=1e-6), detail
        assert res.restored
    journal = read_journal(tmp_path / f"{fault}-{phase}" / "journal.jsonl")
    assert journal.entries[-1].state == res.state
    events = [e.event for e in journal.entries]
    if fault == "cut":  # 8 s without the vehicle: a link loss (or a restore that waits it out)
        assert res.outcome == faults.SAFE_STOP, detail
        if phase != "during_revert":
            assert any(isinstance(e, ses.LinkLost) for e in events), detail
    if (fault, phase) in {("delay", "during_maneuver"), ("duplicate", "during_write")}:
        assert res.continued, detail  # the session flew on (not a spurious stop)
    if fault == "restart":  # its gains reset without a link loss: noticed, then restored
        assert "vehicle restarted" in res.reason and res.outcome == faults.SAFE_STOP, detail
    if phase == "during_revert":
        assert res.outcome == faults.SAFE_STOP and res.harness_stop, detail
    stats = res.relay["down"]
    touched = {"drop20": "dropped", "delay": "forwarded", "duplicate": "duplicated",
               "reorder": "reordered", "corrupt": "corrupted", "cut": "dropped",
               "restart": "forwarded"}[fault]
    assert stats[touched] > 0  # the fault did act on the traffic
