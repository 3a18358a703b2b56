"""The final summary of an interrupted session describes one maneuver, at the gains it flew.

Built from the real journal of examples/paper_session: replayed up to a point, then aborted (the
revert confirmed). Before the fix the summary printed the restored gains with "± nan", the
metrics of the last maneuver beside the closed loop of maneuver 1 (the maneuver at the restored
gains), and an open loop identical to that closed loop.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundtune.protocol import session as ses
from groundtune.session.journal import config_from_header, read_journal
from groundtune.session.summary import format_summary, summarize, summary_json

JOURNAL = Path(__file__).parents[2] / "examples" / "paper_session" / "journal.jsonl"


def _aborted_after(n_estimates: int) -> tuple[ses.Session, ses.SessionConfig]:
    journal = read_journal(JOURNAL)
    config = config_from_header(journal.header)
    machine = ses.Session(config)
    seen = 0
    for event in journal.events:
        if seen >= n_estimates:
            break
        machine.handle(event)
        seen += isinstance(event, ses.EstimateReady)
    commands = machine.handle(ses.OperatorAbort(1e4, "Ctrl-C"))
    for cmd in commands:
        if isinstance(cmd, ses.RevertGains):
            for name, value in cmd.values:
                machine.handle(ses.ParamConfirmed(1e4, name, value))
    assert machine.outcome is not None and machine.outcome.stop is None
    return machine, config


def test_an_aborted_summary_reports_the_last_accepted_maneuver_at_its_own_gains() -> None:
    machine, config = _aborted_after(4)  # maneuvers 1-4; the 4th perturbs SAS_KQ
    state = machine.tuner_state
    assert state is not None
    last = state.history[-1]
    assert last.plan.role == "perturbation"
    s = summarize(machine.outcome, state, config.tuner)
    assert s.basis == "maneuver 4 (perturbation)"
    assert s.gains == pytest.approx(last.plan.gains)
    assert s.metrics == pytest.approx(tuple(last.observation.metrics.values))
    assert s.closed_loop is last.observation.model
    # the open loop is the closed loop with the gains flown removed: not the same matrices
    assert s.open_loop is not None and not np.allclose(s.open_loop.a_matrix,
                                                       s.closed_loop.a_matrix)
    text = format_summary(s)
    assert "nan" not in text
    assert "last accepted one, maneuver 4 (perturbation)" in text
    assert "closed loop (gains of maneuver 4 (perturbation))" in text
    assert "SAS_KQ       = +0.0" in text and "± n/a" in text
    assert "vehicle gains now: SAS_KALPHA=+0.0000, SAS_KQ=+0.0000" in text
    assert summary_json(s)["basis"] == "maneuver 4 (perturbation)"


def test_an_abort_before_any_estimate_says_n_a_everywhere() -> None:
    machine, config = _aborted_after(0)
    s = summarize(machine.outcome, machine.tuner_state, config.tuner)
    text = format_summary(s)
    assert s.basis == "none" and s.gains == () and s.metrics == ()
    assert "nan" not in text.lower().replace("n/a", "")
    assert "SAS_KALPHA   = n/a" in text and "zeta           = n/a" in text
    assert "equivalent delay tau = n/a" in text and "closed loop (n/a): n/a" in text


def test_a_converged_summary_is_unchanged_in_kind() -> None:
    journal = read_journal(JOURNAL)
    config = config_from_header(journal.header)
    machine = ses.Session(config)
    for event in journal.events:
        machine.handle(event)
    s = summarize(machine.outcome, machine.tuner_state, config.tuner)
    assert s.basis == "final" and all(math.isfinite(x) for x in s.gain_sigmas)
    text = format_summary(s)
    assert "closed loop (final gains)" in text and "(2σ)" in text and "n/a" not in text


def test_report_html_of_an_aborted_journal_names_the_maneuver_and_no_nan(tmp_path: Path) -> None:
    from groundtune.commands.report import make_report
    from groundtune.session.journal import JournalWriter

    source = read_journal(JOURNAL)
    config = config_from_header(source.header)
    machine = ses.Session(config)
    path = tmp_path / "journal.jsonl"
    with JournalWriter(path, source.header) as out:
        def feed(event: ses.Event) -> list[ses.Command]:
            commands = machine.handle(event)
            out.record(event, commands, machine.state)
            return commands

        seen = 0
        for event in source.events:
            if seen >= 4:
                break
            feed(event)
            seen += isinstance(event, ses.EstimateReady)
        for cmd in feed(ses.OperatorAbort(1e4, "Ctrl-C")):
            if isinstance(cmd, ses.RevertGains):
                for name, value in cmd.values:
                    feed(ses.ParamConfirmed(1e4, name, value))
    files = make_report(path, tmp_path / "report", tlog=None)
    page = files.html.read_text()
    assert "nan" not in page.replace("nanc", "")  # no '± nan' anywhere
    assert "flown in maneuver 4 (perturbation)" in page and "± n/a" in page
    assert "closed loop (gains of maneuver 4 (perturbation))" in page


def test_params_export_refuses_a_journal_without_final_gains(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from groundtune.cli import main
    from groundtune.session.journal import JournalWriter

    source = read_journal(JOURNAL)
    machine = ses.Session(config_from_header(source.header))
    path = tmp_path / "journal.jsonl"
    with JournalWriter(path, source.header) as out:
        for event in source.events[:4]:  # maneuver 1 identified, then the link is gone
            out.record(event, machine.handle(event), machine.state)
    status = main(["params", "export", "--journal", str(path)])
    err = capsys.readouterr().err
    assert status == 2 and "no final gains" in err and "--connect" in err, err
