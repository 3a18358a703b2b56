"""The session journal: lossless JSONL, resumable and replayable to the same decisions."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _gt_synthetic_plant import FakeVehicle, NoisyPlant, session_config

from groundtune.errors import DataError
from groundtune.protocol import session as ses
from groundtune.session.journal import (
    JournalWriter,
    decode,
    encode,
    read_journal,
    rebuild_session,
    replay_journal,
)

PRE = {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0}
HEADER = {"scenario": {"scenario": {"name": "synthetic"}}, "options": {"keep": False}}


class Killed(Exception):
    """Stands for the process being killed."""


def _vehicle(seed: int = 7) -> FakeVehicle:
    return FakeVehicle(NoisyPlant((0.001, 0.001), b_error=0.85, seed=seed), dict(PRE))


def _journaled_run(path: Path, seed: int = 7) -> tuple[FakeVehicle, ses.Session]:
    v = _vehicle(seed)
    s = ses.Session(session_config())
    with JournalWriter(path, HEADER) as j:
        v.journal = j
        v.run(s)
    return v, s


def test_values_round_trip_exactly(tmp_path: Path) -> None:
    v, s = _journaled_run(tmp_path / "j.jsonl")
    for cmd in v.commands:
        back = decode(json.loads(json.dumps(encode(cmd))))
        assert type(back) is type(cmd) and encode(back) == encode(cmd)
    obs = NoisyPlant().fly((0.1, 0.02))
    back = decode(json.loads(json.dumps(encode(obs))))
    np.testing.assert_array_equal(back.metrics.cov, obs.metrics.cov)  # bit-exact floats
    assert back.model is not None and obs.model is not None
    np.testing.assert_array_equal(back.model.a_matrix, obs.model.a_matrix)
    nan = decode(json.loads(json.dumps(encode((math.nan, np.array([1j, math.inf]))))))
    assert math.isnan(nan[0]) and nan[1][0] == 1j and nan[1][1] == math.inf


def test_journal_replays_to_the_same_decisions(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    v, s = _journaled_run(path)
    journal = read_journal(path)
    assert journal.header["format"] == "groundtune-journal/1" and not journal.truncated
    report = replay_journal(journal, session_config())
    assert report.identical and report.matched == len(journal.entries)
    assert report.session.state is s.state
    assert encode(report.session.outcome) == encode(s.outcome)


def test_replay_detects_a_changed_estimate(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    _journaled_run(path)
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        rec = json.loads(line)
        if rec.get("event", {}).get("__type__") == "EstimateReady":
            rec["event"]["observation"]["metrics"]["values"]["__nd__"][0] *= 1.05
            lines[i] = json.dumps(rec)
            break
    path.write_text("\n".join(lines) + "\n")
    report = replay_journal(read_journal(path), session_config())
    assert not report.identical


def test_every_line_is_on_disk_as_soon_as_it_is_written(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    with JournalWriter(path, HEADER) as j:
        j.record(ses.Tick(0.0), [], ses.State.IDLE)
        assert len(path.read_text().splitlines()) == 2  # header + the event, before close
        j.record(ses.Tick(0.5), [], ses.State.IDLE)  # a Tick that changed nothing
        j.note("telemetry", rate_hz=50.0)
    assert len(path.read_text().splitlines()) == 3
    assert read_journal(path).notes[0]["what"] == "telemetry"


def test_an_incomplete_last_line_is_skipped_and_a_corrupt_one_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    _journaled_run(path)
    full = read_journal(path)
    text = path.read_text()
    path.write_text(text[: len(text) - 40])  # killed in the middle of the last line
    cut = read_journal(path)
    assert cut.truncated and len(cut.entries) == len(full.entries) - 1
    lines = text.splitlines()
    lines[3] = lines[3][:20]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match="line 4"):
        read_journal(path)
    path.write_text('{"seq": 0, "kind": "event"}\n')
    with pytest.raises(DataError, match="header"):
        read_journal(path)


def test_a_killed_session_resumes_without_repeating_completed_maneuvers(tmp_path: Path) -> None:
    path = tmp_path / "j.jsonl"
    # the uninterrupted reference, same plant noise
    ref_vehicle, ref = _journaled_run(tmp_path / "ref.jsonl")
    # WHEN the process is killed while identifying maneuver 4 (index 3)
    v = _vehicle()
    s = ses.Session(session_config())

    def kill(cmd: ses.Identify) -> ses.Event | None:
        if cmd.maneuver == 3:
            raise Killed
        return None

    v.on_identify = kill
    with JournalWriter(path, HEADER) as j:
        v.journal = j
        with pytest.raises(Killed):
            v.run(s)
    assert s.tuner_state is not None
    done = len(s.tuner_state.history)
    assert done == 3
    # THEN the journal rebuilds the same state ...
    journal = read_journal(path)
    again = rebuild_session(journal.events, session_config())
    assert again.state is s.state and encode(again.tuner_state) == encode(s.tuner_state)
    # ... and, resumed on a restarted vehicle, flies only the rest
    v2 = FakeVehicle(v.plant, dict(v.params), t_s=1000.0)
    with JournalWriter(path, append=True) as j:
        v2.journal = j
        out = v2.run(again, first=ses.Resume(1000.0, v2.gains()))
    assert out.converged
    started = [c.maneuver for c in v2.commands if isinstance(c, ses.StartExcitation)]
    assert started[0] == 3 and all(m >= 3 for m in started)
    assert len(started) == out.maneuvers_used - done
    assert out.maneuvers_used == ref.outcome.maneuvers_used  # type: ignore[union-attr]
    # the whole journal (with its Resume) still replays to the same decisions
    assert replay_journal(read_journal(path), session_config()).identical


def test_appending_needs_an_existing_journal_and_a_new_one_needs_a_header(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="header"):
        JournalWriter(tmp_path / "new.jsonl")
    (tmp_path / "empty.jsonl").write_text("")
    with pytest.raises(DataError, match="empty"):
        JournalWriter(tmp_path / "empty.jsonl", append=True)
    with pytest.raises(DataError, match="cannot journal"):
        encode(object())


def test_the_header_rebuilds_the_session_configuration(tmp_path: Path) -> None:
    from groundtune.session.journal import config_from_header, journal_header
    from groundtune.session.scenario import builtin_scenario

    sc = builtin_scenario("nonzero_start")
    path = tmp_path / "j.jsonl"
    with JournalWriter(path, journal_header(sc, keep=True, mode="sim", seed=3)):
        pass
    header = read_journal(path).header
    assert header["options"]["seed"] == 3
    assert config_from_header(header) == sc.session_config(keep=True, mode="sim")
    assert not config_from_header(header, keep=False).keep
    with pytest.raises(DataError, match="no scenario"):
        config_from_header({"format": "groundtune-journal/1"})


def test_an_aborted_session_resumes_from_its_journal_without_repeating_maneuvers(
        tmp_path: Path) -> None:
    """Ctrl-C during maneuver 4 restores the pre-session gains and ends ABORTED; ``--resume``
    of that journal flies maneuver 4 again and the rest, never the completed three."""
    path = tmp_path / "j.jsonl"
    _, ref = _journaled_run(tmp_path / "ref.jsonl")
    v = _vehicle()
    s = ses.Session(session_config())
    v.on_excite = lambda c: ses.OperatorAbort(v.t_s, "Ctrl-C") if c.maneuver == 3 else None
    with JournalWriter(path, HEADER) as j:
        v.journal = j
        first = v.run(s)
    assert first.state == "aborted" and first.restored and v.params == PRE
    again = rebuild_session(read_journal(path).events, session_config())
    assert again.state is ses.State.ABORTED
    v2 = FakeVehicle(v.plant, dict(v.params), t_s=1000.0)
    with JournalWriter(path, append=True) as j:
        v2.journal = j
        out = v2.run(again, first=ses.Resume(1000.0, v2.gains()))
    assert out.state == "done" and out.converged
    started = [c.maneuver for c in v2.commands if isinstance(c, ses.StartExcitation)]
    assert started[0] == 3 and all(m >= 3 for m in started)
    assert out.maneuvers_used == ref.outcome.maneuvers_used  # type: ignore[union-attr]
    assert replay_journal(read_journal(path), session_config()).identical


def test_resuming_an_unsafe_abort_refuses_the_update_again_and_writes_nothing() -> None:
    cfg = session_config(safety={"min_zeta": 0.75})
    v = _vehicle()
    s = ses.Session(cfg)
    assert v.run(s).state == "aborted"
    writes_before = len(v.writes)
    cmds = s.handle(ses.Resume(2000.0, v.gains()))
    refused = [c for c in cmds if isinstance(c, ses.Refused)]
    assert len(refused) == 1 and s.state is ses.State.ABORTED
    assert not any(isinstance(c, (ses.WriteGains, ses.RevertGains)) for c in cmds)
    assert len(v.writes) == writes_before and v.params == PRE


def test_done_sessions_stay_done_on_resume(tmp_path: Path) -> None:
    _, ref = _journaled_run(tmp_path / "ref.jsonl")
    assert ref.state is ses.State.DONE
    assert ref.handle(ses.Resume(5000.0, ())) == []
