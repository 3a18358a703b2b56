"""End to end: a live session with a pre-rolled maneuver 1 (issue 14) over real MAVLink on
loopback against the built-in SITL: ``scenarios/paper_fr_pair.toml`` with ``[excitation]
preroll_s = 1.5``, and with ``preroll_s = 1.0``, ``preroll_lead_s = 0.5`` (the pre-roll in the
lead: maneuver 1 keeps its 13 s), flown by ``groundtune tune`` as an operator runs it (default
``--speedup``).

Maneuver 1 (the open loop, one multisine: ``sign_pair_from = 2``) plays the period's last 1.5 s
after the quiet lead and then the period, onboard (MAV_CMD_USER_1 param7): its window is
1.5 + 1.5 + 10 + 1.5 = 14.5 s and it is identified on exactly the period, 3-13 s into the
window. The later maneuvers are sign pairs as without the pre-roll (26-s windows, no pre-roll).
``groundtune replay`` of the session's tlog reproduces every maneuver's estimates; without the
journal (``--scenario``, windows from the excitation marker) it cuts each maneuver as it flew.

The stick's fit at ``lead_s`` into each window found the marker's start lost (the window 0.1 s
late) in 2 of 3 maneuvers of one run: groundtune.link.telemetry kept the periodic EXC_ID = 0
sent in the command's millisecond (fixed; tests/unit/test_profiles.py).

Nothing is asserted on the truth. Measured (seed 1, 20x, 2026-12-22): maneuver 1 read zeta
-0.5..-0.0 %, omega_n -0.2..+0.3 % of it in 6 runs (without the pre-roll -2.2..-1.1 %,
-1.9..-1.2 % in 4), and all 10 sessions converged (9 in 3 maneuvers, one in 4) with the truth at
the final gains inside the 2 % thresholds; but single live runs are not a statistic
(tests/integration/test_preroll_sitl.py and the README's table judge the pre-roll in process).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.commands._id_settings import IdentificationSettings
from groundtune.commands.replay import replay_with_settings
from groundtune.core.excitation import generate
from groundtune.core.identify import identify
from groundtune.protocol import session as ses
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, Scenario, load_scenario
from tests.tlog_stick import stick_and_texts

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

#: (preroll_s, preroll_lead_s): the 1.5-s pre-roll after the scenario's 1.5-s lead (a 14.5-s
#: maneuver 1), and a 1.0-s pre-roll after a 0.5-s quiet lead (13 s, as without a pre-roll)
CASES = {"lead": (1.5, None), "in_lead": (1.0, 0.5)}
REL = 1e-9  # as tests/e2e/test_replay_reproduces_session.py
DT_S = 0.02  # RC_CHANNELS at 50 Hz of vehicle time
ENV = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")


@dataclasses.dataclass(frozen=True)
class Run:
    text: str
    returncode: int
    out: Path
    scenario: Scenario
    scenario_path: Path
    preroll_s: float
    lead_s: float  # maneuver 1's quiet lead


@pytest.fixture(scope="module", params=sorted(CASES))
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Run:
    preroll_s, preroll_lead_s = CASES[request.param]
    tmp = tmp_path_factory.mktemp("preroll")
    text = (SCENARIO_DIR / "paper_fr_pair.toml").read_text(encoding="utf-8")
    # the quick start's own pre-roll lines out (it ships the "in_lead" case), this case's in
    text = re.sub(r"^preroll_(s|lead_s|tail_s) *=.*\n", "", text, flags=re.MULTILINE)
    assert not any(k.startswith("preroll") for k in tomllib.loads(text)["excitation"])
    assert text.count("\nsign_pair_from = 2 ") == 1
    keys = f"\npreroll_s = {preroll_s}" + ("" if preroll_lead_s is None
                                           else f"\npreroll_lead_s = {preroll_lead_s}")
    text = text.replace("\nsign_pair_from = 2 ", f"{keys}\nsign_pair_from = 2 ")
    path = tmp / "paper_fr_pair_preroll.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.excitation["preroll_s"] == preroll_s
    lead = scenario.excitation["lead_s"] if preroll_lead_s is None else preroll_lead_s
    out = tmp / "run"
    proc = subprocess.run([sys.executable, "-m", "groundtune", "tune", "--scenario", str(path),
                           "--out", str(out), "--no-rrd"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=900, check=False, env=ENV)
    return Run(proc.stdout, proc.returncode, out, scenario, path, preroll_s, lead)


def _identified(run: Run) -> list[ses.Identify]:
    return [c for e in read_journal(run.out / "journal.jsonl").entries for c in e.commands
            if isinstance(c, ses.Identify)]


def _notes(run: Run) -> list[dict[str, Any]]:
    return [n["data"] for n in read_journal(run.out / "journal.jsonl").notes
            if n.get("what") == "identification"]


def _stick(tlog: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Vehicle time [s], the stick as ``RC2_TRIM - chan2_raw`` [us] (proportional to eta:
    sitl_bridge.server.mapping), and every STATUSTEXT."""
    t, raw, texts = stick_and_texts(tlog)
    return t, -raw, texts


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a, b)[0, 1])


def test_the_session_completes(run: Run) -> None:
    """Converged (0), or not converged with the pre-session gains restored (1)."""
    assert run.returncode in (0, 1), run.text
    assert read_journal(run.out / "journal.jsonl").entries[-1].state == "done", run.text
    if run.returncode == 1:
        assert "pre-session gains restored and confirmed: yes" in run.text, run.text
    assert len(_notes(run)) == len(_identified(run)) >= 2, run.text


def test_maneuver_1_flies_the_pre_roll_and_the_sign_pairs_do_not(run: Run) -> None:
    """The journal's plans and windows, the vehicle's STATUSTEXT and the stick it reports:
    maneuver 1 plays the period's last ``preroll_s`` from its quiet lead into its window (the
    scenario's ``lead_s`` or ``preroll_lead_s``), then the period; the sign pairs after it play
    none, from ``lead_s``."""
    sc = run.scenario
    lead, tail, period = (sc.excitation[k] for k in ("lead_s", "tail_s", "duration_s"))
    pre_s, lead1 = run.preroll_s, run.lead_s
    cmds = _identified(run)
    first, later = cmds[0], cmds[1:]
    assert first.maneuver == 0 and first.excitation.sign_pair_gap_s == 0.0
    assert first.excitation.spec_preroll_s == pre_s and first.excitation.lead_s == lead1
    assert first.excitation.period_s == (lead1 + pre_s, period)
    assert first.end_s - first.start_s == pytest.approx(lead1 + pre_s + period + tail, abs=0.3)
    for c in later:
        assert c.excitation.sign_pair and c.excitation.spec_preroll_s == 0.0, c
        assert c.excitation.period_s is None, c
        assert c.end_s - c.start_s == pytest.approx(lead + 2 * period + 3.0 + tail, abs=0.3), c
    t, stick, texts = _stick(run.out / "flight.tlog")
    announced = [x for x in texts if x.startswith("EXC ") and ":" in x]
    assert len(announced) == len(cmds), texts  # nothing flown again
    assert f"pre-roll {pre_s:g}s" in announced[0] and "pair gap" not in announced[0], texts
    assert all("pair gap 3s" in x and "pre-roll" not in x for x in announced[1:]), texts
    for c in cmds:
        flown = c.excitation
        lead = flown.lead_s
        spec = dataclasses.replace(sc.excitation_spec(), sign_pair_gap_s=flown.sign_pair_gap_s,
                                   preroll_s=flown.spec_preroll_s)
        signal = generate(spec, DT_S)
        grid = np.arange(0.0, float(signal.t_s[-1]), DT_S)
        # where in the window the flown stick fits the planned signal best: at lead_s
        lags = np.arange(lead - 0.3, lead + 0.3 + 1e-9, DT_S)
        fits = [_corr(np.interp(c.start_s + lag + grid, t, stick), signal.u_rad[:grid.size])
                for lag in lags]
        best = int(np.argmax(fits))
        assert abs(lags[best] - lead) <= 2 * DT_S and fits[best] > 0.99, (c.maneuver, lags[best],
                                                                          fits[best])
        quiet = np.interp(c.start_s + np.arange(0.0, lead - 0.1, DT_S), t, stick)
        assert np.max(np.abs(quiet)) <= 1.0, (c.maneuver, quiet)  # the quiet lead (PWM, us)
    # maneuver 1's stick moves from lead_s on and its first preroll_s is the period's end (from
    # one sample in: the stick steps onto the signal, and between the window's grid and the
    # vehicle's samples the first point interpolates the step)
    into = np.arange(DT_S, pre_s, DT_S)
    pre = np.interp(first.start_s + lead1 + into, t, stick)
    end = np.interp(first.start_s + lead1 + period + into, t, stick)
    assert np.std(pre) > 5.0, pre  # 1 deg of 25 = 20 us peak
    assert _corr(pre, end) > 0.99 and np.max(np.abs(pre - end)) <= 2.0, (pre, end)


def test_maneuver_1_is_identified_on_its_period(run: Run) -> None:
    """The session's estimate of maneuver 1 is the identification of its record's period
    (``IdentifyOptions.period_s``), not of the whole record: the record the session had (as
    ``replay`` rebuilds it from the tlog) identified on the period equals the journal within
    ``REL``, identified whole it does not."""
    journal = run.out / "journal.jsonl"
    sc = run.scenario
    settings = IdentificationSettings(scenario=sc, options=sc.identify_options(),
                                      hold_tau=bool(sc.strategy["hold_tau"]), source="test",
                                      overrides=(), journal=journal)
    outcome = replay_with_settings(run.out / "flight.tlog", settings).maneuvers[0]
    record, flown = outcome.extraction.record, _identified(run)[0].excitation
    assert record is not None, outcome.error
    note = _notes(run)[0]
    options = sc.identify_options(None, flown)
    on_period = identify(record, options)
    whole = identify(record, dataclasses.replace(options, period_s=None, excited_hz=None))
    assert record.duration_s == pytest.approx(flown.window_s, abs=0.3)  # the whole record
    lines = np.asarray(on_period.freq_hz)
    assert np.allclose(np.diff(lines), 1.0 / flown.duration_s), lines  # the period's DFT bins
    want = np.asarray(note["metrics"])
    assert np.all(np.abs(on_period.metrics.values - want) <= REL * np.abs(want)), (
        on_period.metrics.values, want)
    assert np.max(np.abs(np.asarray(whole.metrics.values) / want - 1.0)) > 1e-4, (
        whole.metrics.values, want)


def _close(a: Any, b: Any) -> bool:
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= REL * np.maximum(np.abs(y),
                                                                                1e-12)))


def test_replay_of_the_tlog_reproduces_every_maneuver(run: Run) -> None:
    """``groundtune replay FILE --json`` (settings, windows, plans and held delays from the
    journal beside the tlog) returns every maneuver's delay, theta and metrics as the session
    journaled them, within ``REL`` relative; maneuver 1 on its period, the rest as sign pairs."""
    notes = _notes(run)
    proc = subprocess.run([sys.executable, "-m", "groundtune", "replay",
                           str(run.out / "flight.tlog"), "--json"],
                          capture_output=True, text=True, timeout=300, check=False, env=ENV)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["settings"]["journal"], doc["settings"]
    replayed = [m for m in doc["maneuvers"] if m["ok"]]
    assert len(replayed) == len(notes) == len(doc["maneuvers"]), doc["maneuvers"]
    for note, m in zip(notes, replayed, strict=True):
        ident = m["identification"]
        got = {"tau_s": ident["tau_s"], "theta": ident["theta"], "metrics": ident["gamma"]}
        for key in ("tau_s", "theta", "metrics"):
            assert _close(got[key], note[key]), (note["maneuver"], key, got[key], note[key])
    lead = run.scenario.excitation["lead_s"]
    period = run.scenario.excitation["duration_s"]
    assert replayed[0]["identification"]["options"]["period_s"] == [run.lead_s + run.preroll_s,
                                                                    period]
    assert all(m["identification"]["options"]["period_s"] is None for m in replayed[1:])
    assert all(m["identification"]["options"]["sign_pair_s"] == [lead, period, 3.0]
               for m in replayed[1:])


def test_replay_without_the_journal_cuts_each_maneuver_as_it_flew(run: Run,
                                                                  tmp_path: Path) -> None:
    """``groundtune replay FILE --scenario S`` of the tlog alone: the marker's windows (their
    own 1-s lead), maneuver 1 cut at its period and the rest into pairs by their marker runs'
    lengths (before, maneuver 1 was refused as a pair too short and the pairs' halves cut 0.5 s
    late: zeta -1.0 to -2.2 sigma off the journal in 7 runs). The windows are not the
    session's (lead 1 s, not 1.5 s), so the estimates are not equal: each within 2 sigma of the
    journal's (7 runs: maneuver 1 within 0.005 sigma, the pairs within 1.0 sigma)."""
    tlog = tmp_path / "flight.tlog"
    shutil.copy(run.out / "flight.tlog", tlog)
    proc = subprocess.run([sys.executable, "-m", "groundtune", "replay", str(tlog),
                           "--scenario", str(run.scenario_path), "--json"],
                          capture_output=True, text=True, timeout=300, check=False, env=ENV)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert not doc["settings"]["journal"], doc["settings"]
    notes = _notes(run)
    assert [m["ok"] for m in doc["maneuvers"]] == [True] * len(notes), doc["maneuvers"]
    lead, period = 1.0, run.scenario.excitation["duration_s"]  # the marker window's lead
    options = [m["identification"]["options"] for m in doc["maneuvers"]]
    assert options[0]["period_s"] == [lead + run.preroll_s, period]
    assert not options[0]["sign_pair_s"]
    assert all(o["sign_pair_s"] == [lead, period, 3.0] for o in options[1:]), options
    for note, m in zip(notes, doc["maneuvers"], strict=True):
        got, want = np.asarray(m["identification"]["gamma"]), np.asarray(note["metrics"])
        sigma = np.sqrt(np.diag(np.asarray(note["metric_cov"])))
        assert np.all(np.abs(got - want) <= 2.0 * sigma), (note["maneuver"], got, want, sigma)
