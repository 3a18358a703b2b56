"""Faults during a real tuning session: each ends with the pre-session gains on the vehicle.

The vehicle is a SITL server in this process (so the test can read its true gains); the ground
station is a separate ``groundtune tune --connect`` process, interrupted, cut off or killed while
it flies. The pre-session gains are non-zero, so a restore is told apart from a reset.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundtune.evaluation.sim_setup import sim_config
from groundtune.protocol import session as ses
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation
from sitl_bridge.server.cli import warm_up

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

PAPER = SCENARIO_DIR / "paper_baseline.toml"
PRE_SESSION = {"SAS_KALPHA": -0.02, "SAS_KQ": 0.01}


class Vehicle:
    """A SITL server with non-zero gains, telemetry to ``target``."""

    def __init__(self, target: tuple[str, int], tmp: Path, speedup: float = 8.0) -> None:
        params = tmp / "vehicle.params"
        params.write_text("".join(f"{k},{v}\n" for k, v in PRE_SESSION.items()))
        sim = make_simulation(sim_config(load_scenario(PAPER)), seed=5)
        warm_up(sim)  # first calls (compiled airframe, first excitation) before the clock runs
        self.server = SitlServer(ServerConfig(udp_target=target, speedup=speedup, seed=5,
                                              params_file=params), sim=sim)
        self.server.start()

    def gains(self) -> dict[str, float]:
        k_alpha, k_q = self.server.sim.gains
        return {"SAS_KALPHA": k_alpha, "SAS_KQ": k_q}

    def close(self) -> None:
        self.server.stop()
        self.server.close()


@pytest.fixture
def vehicle(tmp_path: Path) -> Iterator[tuple[Vehicle, str]]:
    port = free_udp_port()
    v = Vehicle(("127.0.0.1", port), tmp_path)
    try:
        yield v, f"udpin:127.0.0.1:{port}"
    finally:
        v.close()


def _tune(url: str, out: Path, *extra: str, scenario: Path = PAPER) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario",
           str(scenario), "--out", str(out), "--no-rrd", *extra]
    env = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)


def _started(journal: Path) -> list[ses.StartExcitation]:
    if not journal.exists():
        return []
    out = []
    for line in journal.read_text().splitlines():
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            continue
        for c in obj.get("commands", []):
            if isinstance(c, dict) and c.get("__type__") == "StartExcitation":
                out.append(c)
    return out


def _wait_for(pred: object, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():  # type: ignore[operator]
            return
        time.sleep(0.05)
    raise AssertionError("condition not reached in time")


def _roles(journal: Path) -> list[str]:
    return [ses_cmd.get("role", "") for ses_cmd in _started(journal)]  # type: ignore[union-attr]


def test_ctrl_c_during_a_perturbation_restores_the_pre_session_gains(
        vehicle: tuple[Vehicle, str], tmp_path: Path) -> None:
    v, url = vehicle
    out = tmp_path / "run"
    proc = _tune(url, out)
    # wall seconds: a loaded machine (two busy processes beside the suite) took over 120 s
    _wait_for(lambda: "perturbation" in _roles(out / "journal.jsonl"), 600.0)
    assert v.gains() != pytest.approx(PRE_SESSION)  # the session's gains are on the vehicle
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 1, text
    assert v.gains() == pytest.approx(PRE_SESSION, abs=1e-6)
    journal = read_journal(out / "journal.jsonl")
    assert journal.entries[-1].state == "aborted"
    assert any(isinstance(e.event, ses.OperatorAbort) for e in journal.entries)
    assert "restored and confirmed: yes" in text


def test_link_cut_mid_maneuver_ends_with_the_pre_session_gains_and_resumes(
        tmp_path: Path) -> None:
    port = free_udp_port()
    relay = FaultRelay(("127.0.0.1", port), seed=2)
    v = Vehicle(relay.address, tmp_path)
    relay.target = v.server.udp_address  # type: ignore[assignment]
    relay.start()
    try:
        proc = _tune(f"udpout:{relay.address[0]}:{relay.address[1]}", tmp_path / "run")
        # the cut starts once the first maneuver was commanded, not at a fixed wall time (on a
        # loaded machine the ground station was still starting, and the cut missed the session)
        _wait_for(lambda: _started(tmp_path / "run" / "journal.jsonl"), 600.0)
        both = Faults(cuts=((time.monotonic() - relay.started_at + 0.5, 8.0),))  # > 5-s timeout
        relay.faults = {"up": both, "down": both}
        text = proc.communicate(timeout=600)[0].decode()
        journal = read_journal(tmp_path / "run" / "journal.jsonl")
        assert any(isinstance(e.event, ses.LinkLost) for e in journal.entries), text
        assert journal.entries[-1].state == "aborted", text
        assert v.gains() == pytest.approx(PRE_SESSION, abs=1e-6)
        assert proc.returncode == 1
        # THEN --resume of the aborted journal finishes the session, flying the maneuver that
        # was cut again but none that had been completed
        done = {e.event.maneuver for e in journal.entries
                if isinstance(e.event, ses.EstimateReady)}
        resumed = _tune(f"udpout:{relay.address[0]}:{relay.address[1]}", tmp_path / "run",
                        "--resume", str(tmp_path / "run" / "journal.jsonl"))
        text = resumed.communicate(timeout=300)[0].decode()
        after = read_journal(tmp_path / "run" / "journal.jsonl")
        assert after.entries[-1].state == "done", text
        flown = [c["maneuver"] for c in _started(tmp_path / "run" / "journal.jsonl")]
        for m in done:
            assert flown.count(m) == 1, (m, flown)
        finish = [c for e in after.entries for c in e.commands if isinstance(c, ses.Finish)]
        if finish[-1].outcome.converged:
            assert v.gains() == pytest.approx(dict(finish[-1].outcome.vehicle_gains), abs=1e-6)
        else:
            assert v.gains() == pytest.approx(PRE_SESSION, abs=1e-6)
    finally:
        relay.stop()
        v.close()


def test_resume_after_a_killed_ground_station_does_not_refly_completed_maneuvers(
        vehicle: tuple[Vehicle, str], tmp_path: Path) -> None:
    v, url = vehicle
    out = tmp_path / "run"
    proc = _tune(url, out)
    _wait_for(lambda: len(_started(out / "journal.jsonl")) >= 3, 120.0)
    proc.kill()  # SIGKILL: no cleanup, no revert
    proc.wait(10)
    before = read_journal(out / "journal.jsonl")
    done_before = {e.event.maneuver for e in before.entries
                   if isinstance(e.event, ses.EstimateReady)}
    assert done_before, "no maneuver was completed before the kill"
    resumed = _tune(url, out, "--resume", str(out / "journal.jsonl"))
    text = resumed.communicate(timeout=300)[0].decode()
    after = read_journal(out / "journal.jsonl")
    assert after.entries[-1].state in ("done", "aborted"), text
    flown = [c["maneuver"] for c in _started(out / "journal.jsonl")]
    for m in done_before:
        assert flown.count(m) == 1, (m, flown)
    assert any(isinstance(e.event, ses.Resume) for e in after.entries)


def test_an_unsafe_proposed_update_is_refused_and_the_pre_session_gains_restored(
        vehicle: tuple[Vehicle, str], tmp_path: Path) -> None:
    """Safety demands more damping (min_zeta 0.75) than the target (0.7): the first update,
    predicted on the maneuver-1 model, is refused and never written; the session ends with the
    pre-session gains confirmed on the vehicle and a journal that names the reason."""
    v, url = vehicle
    strict = tmp_path / "strict.toml"
    text = PAPER.read_text()
    assert "min_zeta = 0.15" in text
    strict.write_text(text.replace("min_zeta = 0.15", "min_zeta = 0.75"))
    out = tmp_path / "run"
    proc = _tune(url, out, scenario=strict)
    stdout = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 1, stdout
    journal = read_journal(out / "journal.jsonl")
    refused = [c for e in journal.entries for c in e.commands if isinstance(c, ses.Refused)]
    assert len(refused) == 1 and "zeta" in refused[0].reasons[0], stdout
    finish = [c for e in journal.entries for c in e.commands if isinstance(c, ses.Finish)]
    assert journal.entries[-1].state == "aborted" and "unsafe" in finish[-1].outcome.reason
    assert finish[-1].outcome.restored
    writes = [c for e in journal.entries for c in e.commands if isinstance(c, ses.WriteGains)]
    assert all(w.values != refused[0].gains for w in writes)  # the unsafe gains never went out
    assert v.gains() == pytest.approx(PRE_SESSION, abs=1e-6)
    assert "restored and confirmed: yes" in stdout
