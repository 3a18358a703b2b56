"""A live session over a radio-like link: the SITL's telemetry through a relay limited to
6 000 bytes/s (a 57 600-baud radio carries about 5 kB/s).

With ``--link-budget 40000`` the ground station asks only for what the identification needs at
the band's rates (the quick start's q and a_z identification: no vane stream) and the session
completes and succeeds by the estimator-free truth at the gains the vehicle flies; without it,
the default streams overflow the link and the ground station says so, once, in its output and
the journal: the loss, the samples arriving late (the radio's queue), and what to do.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from groundtune.evaluation.run_record import within
from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.targets import truth_at, truth_hold
from groundtune.evaluation.variants import variant
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.journal import read_journal
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation
from sitl_bridge.server.cli import warm_up

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.integration]

SCENARIO = SCENARIO_DIR / "paper_fr_pair.toml"
RADIO_B_S = 6000.0
SPEEDUP = 1.5  # the budget is per wall second: 1.5 vehicle seconds of telemetry per second


@contextmanager
def _radio() -> Iterator[tuple[FaultRelay, str, SitlServer]]:
    radio = Faults(bandwidth_bytes_s=RADIO_B_S)
    relay = FaultRelay(("127.0.0.1", free_udp_port()), to_target=radio, from_target=radio)
    sim = make_simulation(sim_config(load_scenario(SCENARIO)), seed=3)
    warm_up(sim)  # first calls (compiled airframe, first excitation) before the clock runs
    server = SitlServer(ServerConfig(udp_target=relay.address, speedup=SPEEDUP, seed=3), sim=sim)
    server.start()
    relay.target = server.udp_address  # type: ignore[assignment]
    relay.start()
    try:
        yield relay, f"udpout:{relay.address[0]}:{relay.address[1]}", server
    finally:
        relay.stop()
        server.stop()
        server.close()


@pytest.fixture
def radio_link() -> Iterator[tuple[FaultRelay, str, SitlServer]]:
    with _radio() as link:
        yield link


@pytest.fixture(scope="module")
def budget_session(tmp_path_factory: pytest.TempPathFactory
                   ) -> Iterator[tuple[str, int, Path, SitlServer]]:
    """One session with ``--link-budget 40000`` through the radio, shared by two tests."""
    run = tmp_path_factory.mktemp("budget") / "run"
    with _radio() as (_, url, server):
        proc = _tune(url, run, "--link-budget", "40000")
        text = proc.communicate(timeout=900)[0].decode()
        yield text, proc.returncode, run, server


def _tune(url: str, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "groundtune", "tune", "--connect", url, "--scenario",
           str(SCENARIO), "--out", str(out), "--no-rrd", "--speedup", f"{SPEEDUP:g}", *extra]
    env = dict(os.environ, MAVLINK20="1", RERUN_ANALYTICS="0")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)


def _notes(journal: Path, what: str) -> list[dict]:
    out = []
    for line in journal.read_text().splitlines():
        obj = json.loads(line)
        if obj.get("kind") == "note" and obj.get("what") == what:
            out.append(obj["data"])
    return out


def _succeeded_by_the_truth(server: SitlServer) -> tuple[bool, tuple[float, ...]]:
    setup = variant(load_scenario(SCENARIO))
    metrics, _, _ = truth_at(setup, tuple(server.sim.gains), truth_hold(setup))
    sc = setup.scenario
    return within(metrics, [m.target for m in sc.metrics],
                  [m.threshold for m in sc.metrics]), metrics


def test_session_completes_through_a_6000_byte_radio_with_a_link_budget(
        budget_session: tuple[str, int, Path, SitlServer]) -> None:
    text, returncode, run, _ = budget_session
    journal = read_journal(run / "journal.jsonl")
    assert journal.entries[-1].state == "done", text
    assert "link budget 40000 bit/s" in text and "ATTITUDE" in text, text
    assert "off: AOA_SSA" in text, text  # q and a_z only: no vane stream
    plan = _notes(run / "journal.jsonl", "link_budget")
    assert plan and plan[0]["bytes_per_s"] <= 5000 * 0.9, plan
    assert plan[0]["rates_hz"]["AOA_SSA"] == 0.0, plan
    assert "losing" not in text, text
    assert returncode in (0, 1), text  # converged, or not converged with the gains restored
    if returncode == 1:
        assert "pre-session gains restored and confirmed: yes" in text, text


def test_the_budget_session_succeeds_by_the_truth(
        budget_session: tuple[str, int, Path, SitlServer]) -> None:
    """Converged, and the truth at the gains flown within the thresholds. Until 2026-12-22 the
    session ran to its budget of 12 maneuvers in 3 of 5 clean-clone suite runs (a non-strict
    xfail then): over the 10-Hz budget streams the identifier read the noise on the 50-Hz grid
    they were interpolated onto and reported +-0.2 % (2 sigma) where its estimates scatter by
    1-5 %. With the raw samples' noise (tests/integration/test_slow_streams_noise.py) it
    converged in 6-8 maneuvers and succeeded in 6 of 6 loaded runs that day. Its per-maneuver
    errors (maneuvers 2 on) average omega_n -1.1..-1.7 %, zeta +0.2..+1.1 % in seven runs: one
    noise realization, not a bias of the live path. The SITL reseeds its noise per excitation,
    so every run replays seed 3's; fresh in-process flights at the same gains with the same
    noise read omega_n -1.6 %, zeta 0.0 % at 10 Hz. The stamps are the samples' own
    (tests/integration/test_sitl_sample_times.py); the zeta offset is the stick's 1-us PWM
    resolution in RC_CHANNELS (rounding the SITL's own samples so moves zeta +0.8..+1.1 %,
    omega_n +0.3..+0.6 % on the same windows, bench/same_noise_flights.py)."""
    text, returncode, _, server = budget_session
    assert returncode == 0, text
    ok, metrics = _succeeded_by_the_truth(server)
    assert ok, (metrics, text)


def test_without_a_budget_the_overloaded_link_is_reported_once(
        radio_link: tuple[FaultRelay, str, SitlServer], tmp_path: Path) -> None:
    relay, url, _ = radio_link
    proc = _tune(url, tmp_path / "run")
    journal = tmp_path / "run" / "journal.jsonl"
    end = time.monotonic() + 180.0
    while time.monotonic() < end and proc.poll() is None:
        if journal.exists() and _notes(journal, "link_overload"):
            break
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=120)[0].decode()
    notes = _notes(journal, "link_overload")
    assert len(notes) == 1, text
    assert notes[0]["loss"] > 0.2, notes
    # the relay's 2048-B queue at 6000 B/s holds 0.34 s: every sample comes that much late
    assert notes[0]["late_s"] is not None and notes[0]["late_s"] > 0.2, notes
    assert text.count("telemetry is losing") == 1, text
    assert "s late (a queue building up" in text, text
    assert "try --link-budget" in text, text
    assert relay.stats["down"].overflow > 0
