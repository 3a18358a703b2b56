"""tlog writing and damage-tolerant reading, scored against the frames that were written."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.link._mav import mavlink, mavutil, new_codec
from groundtune.link.tlog import TlogReader, TlogWriter, read_tlog, strip_signature
from groundtune.testing.synth import SynthConfig, synth_flight

CFG = SynthConfig(duration_s=2.0, maneuvers=((0.5, 1.5),))
FLIGHT = synth_flight(CFG)


def _tlog_bytes(frames: list[tuple[float, bytes]]) -> list[bytes]:
    return [struct.pack(">Q", int(t * 1e6) & ~3) + f for t, f in frames]


def test_round_trip_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "a.tlog"
    with TlogWriter(path) as log:
        for t, frame in FLIGHT.frames:
            log.write_frame(frame, t)
    entries = list(read_tlog(path))
    assert [bytes(e.msg.get_msgbuf()) for e in entries] == [f for _, f in FLIGHT.frames]
    assert all(abs(e.t_unix_s - t) < 5e-6 for e, (t, _) in zip(entries, FLIGHT.frames,
                                                                 strict=True))
    assert entries[0].msg._timestamp == entries[0].t_unix_s


def test_pymavlink_reads_our_tlog_the_same(tmp_path: Path) -> None:
    path = tmp_path / "a.tlog"
    with TlogWriter(path) as log:
        for t, frame in FLIGHT.frames:
            log.write_frame(frame, t)
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    theirs = []
    while (m := conn.recv_msg()) is not None:
        theirs.append(bytes(m.get_msgbuf()))
    conn.close()
    assert theirs == [f for _, f in FLIGHT.frames]


def _damage(chunks: list[bytes], at: list[int], rng: random.Random) -> tuple[bytes, set[int]]:
    """Insert garbage before chunk i (between frames) or inside it (odd positions)."""
    out, lost = bytearray(), set()
    for i, c in enumerate(chunks):
        if i in at:
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            if i % 2:  # inside the frame: it is lost
                cut = rng.randrange(9, len(c))
                out += c[:cut] + junk + c[cut:]
                lost.add(i)
                continue
            out += junk
        out += c
    return bytes(out), lost


def test_garbage_and_truncated_tail_are_skipped_and_counted() -> None:
    chunks = _tlog_bytes(FLIGHT.frames)
    rng = random.Random(5)
    at = [10, 11, 57, 200, 201, 333]
    data, lost = _damage(chunks, at, rng)
    data += chunks[-1][: len(chunks[-1]) // 2]  # a packet cut by the end of the file
    reader = TlogReader(data)
    got = [bytes(e.msg.get_msgbuf()) for e in reader]
    expected = [f for i, (_, f) in enumerate(FLIGHT.frames) if i not in lost]
    assert got == expected
    assert reader.stats.corrupt_regions == len(at)
    assert reader.stats.truncated_tail_bytes == len(chunks[-1]) // 2
    assert reader.stats.damaged and reader.stats.messages == len(expected)


@given(st.lists(st.integers(min_value=0, max_value=len(FLIGHT.frames) - 1), max_size=6),
       st.integers(min_value=0, max_value=2**31))
def test_any_garbage_keeps_every_intact_frame(at: list[int], seed: int) -> None:
    chunks = _tlog_bytes(FLIGHT.frames)
    data, lost = _damage(chunks, sorted(set(at)), random.Random(seed))
    got = [bytes(e.msg.get_msgbuf()) for e in TlogReader(data)]
    assert got == [f for i, (_, f) in enumerate(FLIGHT.frames) if i not in lost]


def test_isolated_time_jump_is_skipped_but_a_new_time_base_is_kept() -> None:
    frames = list(FLIGHT.frames)
    n = len(frames)
    frames[20] = (frames[20][0] + 1e6, frames[20][1])  # one corrupt timestamp
    shifted = [(t + 5000.0, f) if i > n // 2 else (t, f) for i, (t, f) in enumerate(frames)]
    reader = TlogReader(b"".join(_tlog_bytes(shifted)))
    got = [bytes(e.msg.get_msgbuf()) for e in reader]
    assert got == [f for i, (_, f) in enumerate(frames) if i != 20]
    assert reader.stats.time_jumps == 2 and reader.stats.time_jump_skipped == 1


def test_signature_is_stripped_and_setup_signing_never_written(tmp_path: Path) -> None:
    codec = new_codec(1, 1)
    codec.signing.secret_key = bytes(range(32))
    codec.signing.sign_outgoing = True
    codec.signing.timestamp = 1
    signed = bytes(codec.attitude_encode(5, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6).pack(codec))
    assert signed[2] & 1 and len(signed) == 28 + 12 + 13
    plain = strip_signature(signed)
    msg = new_codec().decode(bytearray(plain))  # CRC checked here
    assert not plain[2] & 1 and msg.pitchspeed == pytest.approx(0.5)
    setup = bytes(new_codec().setup_signing_encode(1, 1, bytes(32), 0).pack(new_codec()))
    path = tmp_path / "s.tlog"
    with TlogWriter(path) as log:
        log.write_frame(setup, 1.0)
        log.write_frame(signed, 2.0)
    data = path.read_bytes()
    assert data == struct.pack(">Q", 2_000_000) + plain


def test_writer_flushes_within_the_interval(tmp_path: Path) -> None:
    now = [100.0]
    path = tmp_path / "f.tlog"
    log = TlogWriter(path, flush_interval_s=0.5, clock=lambda: now[0])
    frame = FLIGHT.frames[1][1]
    log.write_frame(frame)
    size_early = path.stat().st_size
    now[0] += 0.6
    log.tick()
    assert path.stat().st_size == 8 + len(frame) and size_early <= 8 + len(frame)
    log.close()


def test_unknown_message_between_valid_frames_is_counted() -> None:
    chunks = _tlog_bytes(FLIGHT.frames[:5])
    unknown = bytearray(chunks[2])
    unknown[8 + 7] = 0xEE  # message id 0xEE..: not in the dialect
    assert 0xEE not in mavlink.mavlink_map
    reader = TlogReader(b"".join(chunks[:2] + [bytes(unknown)] + chunks[3:]))
    assert len(list(reader)) == 4 and reader.stats.unknown_messages == 1


# ---------------------------------------------------------------------------------------------
# groundtune replay on a recorded flight with known truth (the synthetic model's derivatives)

TRUTH_CFG = SynthConfig(noise=1.0, seed=4)
TRUTH_THETA = {"L_alpha": TRUTH_CFG.za, "L_q": 1.0, "M_alpha": TRUTH_CFG.ma,
               "M_q": TRUTH_CFG.mq, "M_eta": TRUTH_CFG.md}


def _replay_json(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[dict, str]:  # type: ignore[type-arg]
    import json

    from groundtune.cli import main

    # the synthetic flight is generated from the equation-error LOES (the reader is under test)
    status = main(["replay", str(path), "--json", "--method", "equation_error"])
    out = capsys.readouterr()
    assert status == 0
    return json.loads(out.out), out.err


def test_replay_recovers_the_known_model(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from groundtune.testing.synth import write_synth_tlog

    write_synth_tlog(str(tmp_path / "f.tlog"), TRUTH_CFG)
    doc, err = _replay_json(tmp_path / "f.tlog", capsys)
    assert err == "" and [m["label"] for m in doc["maneuvers"]] == ["EXC 1", "EXC 2"]
    for m in doc["maneuvers"]:
        ident = m["identification"]
        assert ident["tau_s"] == pytest.approx(TRUTH_CFG.tau_s, abs=0.004)
        got = dict(zip(ident["theta_names"], zip(ident["theta"], ident["theta_se"],
                                                  strict=True), strict=True))
        for name, true in TRUTH_THETA.items():
            value, se = got[name]
            assert abs(value - true) < max(4 * se, 0.08 * abs(true)), (name, value, se, true)


def test_damaged_tlog_replays_with_warning_and_intact_windows_unchanged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight = synth_flight(TRUTH_CFG)
    chunks = _tlog_bytes(flight.frames)
    clean = tmp_path / "clean.tlog"
    clean.write_bytes(b"".join(chunks))
    ref, _ = _replay_json(clean, capsys)
    rng = random.Random(11)
    times = [t - TRUTH_CFG.boot_unix_s for t, _ in flight.frames]
    between = {i for i, t in enumerate(times) if 15.5 < t < 17.0}  # between the maneuvers
    inside1 = {i for i, t in enumerate(times) if 6.0 < t < 12.0}
    attitude2 = [i for i, (_, f) in enumerate(flight.frames)
                 if 22.0 < times[i] < 24.0 and f[7] == 30]  # ATTITUDE frames, maneuver 2
    out = bytearray()
    for i, c in enumerate(chunks):
        if i in between and i % 40 == 0 or i in inside1 and i % 97 == 0:
            out += bytes(rng.randrange(256) for _ in range(rng.randrange(5, 200)))
        if i == attitude2[10]:
            out += c[:20] + b"\xfd\x00garbage" + c[20:]  # this frame is lost
            continue
        out += c
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(bytes(out[: len(out) - 5 * len(chunks[-1]) - 7]))
    doc, err = _replay_json(damaged, capsys)
    assert "warning" in err and "damaged" in err and "corrupt regions" in err
    assert doc["tlog"]["corrupt_regions"] > 3 and doc["tlog"]["truncated_tail_bytes"] > 0
    w1, w2 = (m["identification"] for m in doc["maneuvers"])
    r1, r2 = (m["identification"] for m in ref["maneuvers"])
    assert w1["theta"] == r1["theta"] and w1["gamma"] == r1["gamma"]  # intact: identical
    for a, b, se in zip(w2["theta"], r2["theta"], r2["theta_se"], strict=True):
        assert abs(a - b) < 0.5 * se  # one lost q sample, interpolated


def test_replay_paces_at_the_requested_speed() -> None:
    """Each entry is handed out when the replay's clock reaches its recorded offset / speed; the
    clock here advances only by the replay's own sleeps, so the machine's load cannot matter."""
    data = b"".join(_tlog_bytes(FLIGHT.frames))
    now = [0.0]
    waits: list[float] = []

    def sleep(s: float) -> None:
        waits.append(s)
        now[0] += s

    handed: list[tuple[float, float]] = []  # (recorded time, clock when handed out)
    for entry in TlogReader(data).replay(speed=4.0, sleep=sleep, clock=lambda: now[0]):
        handed.append((entry.t_unix_s, now[0]))
    t_rec = np.array([t for t, _ in handed])
    t_out = np.array([c for _, c in handed])
    assert len(handed) == len(FLIGHT.frames) and t_rec[-1] - t_rec[0] > 1.5
    assert np.allclose(t_out, (t_rec - t_rec[0]) / 4.0, rtol=0.0, atol=1e-9)
    fast = list(TlogReader(data).replay(speed=None, sleep=lambda s: waits.append(-1.0)))
    assert len(fast) == len(handed) and -1.0 not in waits  # as fast as possible: no sleeping


def test_replay_with_the_px4_profile_refuses_naming_alpha(tmp_path: Path) -> None:
    from groundtune.commands.replay import replay_tlog
    from groundtune.errors import DataError
    from groundtune.testing.synth import write_synth_tlog

    write_synth_tlog(str(tmp_path / "f.tlog"), CFG)
    with pytest.raises(DataError, match="alpha_rad.*px4_fixedwing"):
        replay_tlog(tmp_path / "f.tlog", profile="px4_fixedwing", spans=[(0.5, 1.5)])
