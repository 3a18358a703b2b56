"""A recorded flight with ArduPilot's cadence is identified (issue 15, item 2).

ArduPilot at SCHED_LOOP_RATE 50 delivers a 40-Hz stream as a 50-Hz cadence with every fifth slot
empty; a radio loses packets at random. The synthetic recorded flight of
``groundtune.testing.synth`` (known derivatives and delay) is thinned that way, written as a real
.tlog, and replayed by ``groundtune replay``: every maneuver must be identified with the known
model, as the full-rate recording is. The window rule of before (samples missing against the
nominal cadence) refuses the same recording, which is what this test guards against.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from groundtune.cli import main
from groundtune.core.maneuvers import Window, WindowChecks
from groundtune.link._mav import new_codec
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry, extract_window, find_windows
from groundtune.link.tlog import TlogWriter, read_tlog
from groundtune.testing.synth import SynthConfig, synth_flight

CFG = SynthConfig(noise=1.0, seed=4)
TRUTH_THETA = {"L_alpha": CFG.za, "L_q": 1.0, "M_alpha": CFG.ma, "M_q": CFG.mq,
               "M_eta": CFG.md}
SENSORS = {"ATTITUDE", "AOA_SSA", "SCALED_IMU", "RC_CHANNELS", "SERVO_OUTPUT_RAW"}


def _slot(msg: object) -> int | None:
    """The 50-Hz slot of a sensor message (None for the others)."""
    if msg.get_type() not in SENSORS:  # type: ignore[attr-defined]
        return None
    t_ms = getattr(msg, "time_boot_ms", None)
    t_s = t_ms / 1e3 if t_ms is not None else msg.time_usec / 1e6  # type: ignore[attr-defined]
    return int(round(t_s * 50.0))


def _write_thinned(path: Path, drop: Callable[[int, str], bool]) -> float:
    """Write the synthetic flight without the sensor frames ``drop(slot, type)`` selects;
    returns the fraction of sensor frames left out."""
    codec = new_codec()
    kept = dropped = 0
    with TlogWriter(str(path)) as log:
        for ground_s, frame in synth_flight(CFG).frames:
            msg = codec.decode(bytearray(frame))
            slot = _slot(msg)
            if slot is not None and drop(slot, msg.get_type()):
                dropped += 1
                continue
            kept += slot is not None
            log.write_frame(frame, ground_s)
    return dropped / (kept + dropped)


def _replay(path: Path, capsys: pytest.CaptureFixture[str]) -> dict:  # type: ignore[type-arg]
    assert main(["replay", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def _assert_identified(doc: dict) -> None:  # type: ignore[type-arg]
    assert [m["label"] for m in doc["maneuvers"]] == ["EXC 1", "EXC 2"]
    for m in doc["maneuvers"]:
        ident = m["identification"]
        assert ident is not None, m
        assert ident["tau_s"] == pytest.approx(CFG.tau_s, abs=0.006)
        got = dict(zip(ident["theta_names"], zip(ident["theta"], ident["theta_se"],
                                                  strict=True), strict=True))
        for name, true in TRUTH_THETA.items():
            value, se = got[name]
            assert abs(value - true) < max(4 * se, 0.08 * abs(true)), (name, value, se, true)


def test_a_tlog_with_40_hz_in_50_hz_slots_is_identified(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "ardupilot_cadence.tlog"
    lost = _write_thinned(path, lambda slot, _: slot % 5 == 0)
    assert lost == pytest.approx(0.2, abs=0.005)
    _assert_identified(_replay(path, capsys))


def test_the_cadence_rule_of_before_refuses_that_recording(tmp_path: Path) -> None:
    path = tmp_path / "ardupilot_cadence.tlog"
    _write_thinned(path, lambda slot, _: slot % 5 == 0)
    profile = load_profile("sitl")
    tel = Telemetry(profile)
    for entry in read_tlog(path):
        tel.feed(entry.msg)
    (win, _) = find_windows(tel, "markers", lead_s=1.0, tail_s=1.5)
    old = WindowChecks(limits_rad=profile.limits_rad, max_dropout=0.05)
    refused = extract_window(tel, win, checks=old)
    assert not refused.ok and len(refused.reasons) == len(SENSORS), refused.reasons
    assert all("samples missing" in r and "% samples" in r for r in refused.reasons)
    accepted = extract_window(tel, Window(win.t0_s, win.t1_s), band_hz=(0.2, 2.0))
    assert accepted.ok, accepted.reasons


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_tlog_with_20_percent_random_loss_per_stream_is_identified(
        seed: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(seed)
    path = tmp_path / "lossy.tlog"
    lost = _write_thinned(path, lambda *_: bool(rng.random() < 0.2))
    assert lost == pytest.approx(0.2, abs=0.02)
    _assert_identified(_replay(path, capsys))
