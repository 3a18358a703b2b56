"""tlog writing and damage-tolerant reading, scored against the frames that were written."""

from __future__ import annotations

import random
import struct
from pathlib import Path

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
