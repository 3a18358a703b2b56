"""Bad input: damaged tlogs, bad CSV records, NaN or saturated telemetry, no excitation.

Each must end in one clear message naming the problem (``groundtune: error: ...`` and status 2
from the command line), never a traceback, and never a written gain. The inputs are made here
from a synthetic flight whose content is known (``groundtune.testing.synth``), so that each
damage is known exactly. Ends with a bounded, fixed-seed fuzz of the tlog reader.
"""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from groundtune.cli import main
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.maneuvers import Window
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError
from groundtune.link._mav import new_codec
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry, extract_window
from groundtune.link.tlog import TlogReader
from groundtune.protocol import session as ses
from groundtune.session import app, live_identify
from groundtune.session.csvio import write_record
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.synth import SynthConfig, SynthFlight, synth_flight

FIELDS = ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad")
MANEUVER = Window(2.5, 15.5)  # the synthetic flight's first excitation (4..14 s) with margins
BACKUP = (("SAS_KALPHA", -0.02), ("SAS_KQ", 0.01))


@pytest.fixture(scope="module")
def flight() -> SynthFlight:
    return synth_flight(SynthConfig(noise=0.3, seed=1))


def _records(flight: SynthFlight) -> list[bytes]:
    """One tlog record per frame: 8-byte big-endian µs timestamp + frame."""
    return [struct.pack(">Q", int(round(t * 1e6))) + f for t, f in flight.frames]


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.err


def _one_error(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("groundtune: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# -- tlogs --------------------------------------------------------------------------------------
def test_a_good_tlog_is_identified(flight: SynthFlight, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "good.tlog"
    path.write_bytes(b"".join(_records(flight)))
    status, err = _cli(capsys, "replay", str(path))
    assert status == 0 and "error" not in err  # the control: the damage below is what fails


@pytest.mark.parametrize("content, words", [
    (b"", ("empty",)),
    (bytes(random.Random(0).randrange(256) for _ in range(5000)), ("no MAVLink message",
                                                                    "5000 bytes", "corrupt")),
    (b"\x00\x00\x01", ("no MAVLink message", "truncated tail 3 bytes")),
])
def test_a_tlog_without_messages_is_one_clear_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes,
        words: tuple[str, ...]) -> None:
    path = tmp_path / "bad.tlog"
    path.write_bytes(content)
    status, err = _cli(capsys, "replay", str(path))
    line = _one_error(err)
    assert status == 2 and "bad.tlog" in line and all(w in line for w in words), line


def test_a_missing_tlog_is_one_clear_error(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    status, err = _cli(capsys, "replay", str(tmp_path / "nope.tlog"))
    assert status == 2 and "does not exist" in _one_error(err)


def test_a_truncated_tlog_keeps_every_complete_packet(flight: SynthFlight, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    records = _records(flight)
    keep = len(records) // 3
    cut = records[keep][:11]  # the next record cut inside its frame
    path = tmp_path / "cut.tlog"
    path.write_bytes(b"".join(records[:keep]) + cut)
    reader = TlogReader(path)
    got = list(reader)
    assert len(got) == keep and reader.stats.truncated_tail_bytes == len(cut)
    status, err = _cli(capsys, "replay", str(path))
    assert "Traceback" not in err and f"truncated tail {len(cut)} bytes" in err
    assert status in (0, 1)  # the maneuvers before the cut are still reported


def test_out_of_order_timestamps_are_skipped_and_counted(flight: SynthFlight, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    records = _records(flight)
    bad = set(range(100, len(records), 50))
    for i in bad:  # one record stamped an hour back among well-ordered neighbours
        t = struct.unpack(">Q", records[i][:8])[0] - 3_600_000_000
        records[i] = struct.pack(">Q", t) + records[i][8:]
    path = tmp_path / "jumps.tlog"
    path.write_bytes(b"".join(records))
    reader = TlogReader(path)
    got = list(reader)
    assert reader.stats.time_jump_skipped == len(bad) and len(got) == len(records) - len(bad)
    assert all(b.t_unix_s >= a.t_unix_s for a, b in zip(got, got[1:], strict=False))
    status, err = _cli(capsys, "replay", str(path))
    assert "Traceback" not in err and f"({len(bad)} packets skipped)" in err


# -- CSV records (groundtune identify) ----------------------------------------------------------
@pytest.fixture(scope="module")
def csv_lines(flight: SynthFlight, tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    k = (flight.t_s >= MANEUVER.t0_s) & (flight.t_s <= MANEUVER.t1_s)
    alpha, q, az, eta, delta = (flight.truth[n][k] for n in FIELDS)
    rec = ShortPeriodRecord(flight.t_s[k], alpha, q, az, eta, delta, v0_m_s=24.384)
    path = tmp_path_factory.mktemp("csv") / "good.csv"
    write_record(path, rec)
    return path.read_text().splitlines()


def _set(lines: list[str], row: int, col: int, value: str) -> None:
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)


def _no_excitation(lines: list[str]) -> None:
    for row in range(2, len(lines)):
        _set(lines, row, 4, "0")
        _set(lines, row, 5, "0")


CSV_CASES: dict[str, tuple[Any, tuple[str, ...]]] = {
    "nan": (lambda L: _set(L, 100, 1, "nan"), ("column alpha", "NaN")),
    "inf": (lambda L: _set(L, 120, 2, "inf"), ("column q", "NaN/inf")),
    "duplicated_row": (lambda L: L.insert(200, L[200]), ("not strictly increasing",)),
    "duplicated_time": (lambda L: _set(L, 200, 0, L[199].split(",")[0]),
                        ("not strictly increasing",)),
    "swapped_rows": (lambda L: L.__setitem__(slice(300, 302), [L[301], L[300]]),
                     ("not strictly increasing",)),
    "text": (lambda L: _set(L, 50, 3, "abc"), ("column az", "'abc' is not a number")),
    "no_rows": (lambda L: L.__delitem__(slice(2, None)), ("at least 8 samples",)),
    "no_header": (lambda L: L.__delitem__(1), ("header",)),
    "no_excitation": (_no_excitation, ("no power", "no excitation")),
}


@pytest.mark.parametrize("method", ["equation_error", "frequency_response"])
def test_a_good_csv_is_identified(method: str, csv_lines: list[str], tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "good.csv"
    path.write_text("\n".join(csv_lines) + "\n")
    status, err = _cli(capsys, "identify", "--method", method, str(path))
    assert status == 0 and err == ""


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_a_bad_csv_is_one_clear_error(case: str, csv_lines: list[str], tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    damage, words = CSV_CASES[case]
    lines = list(csv_lines)
    damage(lines)
    path = tmp_path / f"{case}.csv"
    path.write_text("\n".join(lines) + "\n")
    status, err = _cli(capsys, "identify", str(path))
    line = _one_error(err)
    assert status == 2 and all(w in line for w in words), line


def test_no_excitation_with_a_held_delay_is_one_clear_error(
        csv_lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = list(csv_lines)
    _no_excitation(lines)
    path = tmp_path / "flat.csv"
    path.write_text("\n".join(lines) + "\n")
    status, err = _cli(capsys, "identify", str(path), "--tau", "0.05")
    assert status == 2 and "no excitation" in _one_error(err)


# -- telemetry (the live path) ------------------------------------------------------------------
def _telemetry(flight: SynthFlight, damage: Any = None) -> Telemetry:
    """The flight's frames decoded and fed to a Telemetry; ``damage(msg)`` edits a message."""
    codec = new_codec()
    tel = Telemetry(load_profile("sitl"), system_id=1)
    for _, frame in flight.frames:
        for msg in codec.parse_buffer(frame) or []:
            if damage is not None:
                damage(msg)
            tel.feed(msg)
    return tel


def _in_maneuver(msg: Any, kind: str) -> bool:
    if msg.get_type() != kind:
        return False
    t = msg.time_usec * 1e-6 if hasattr(msg, "time_usec") else msg.time_boot_ms * 1e-3
    return bool(5.0 <= t <= 6.0)


def test_good_telemetry_gives_a_record(flight: SynthFlight) -> None:
    res = extract_window(_telemetry(flight), MANEUVER, v0_m_s=24.384)
    assert res.ok and not res.reasons


def test_nan_telemetry_is_refused_naming_the_signal(flight: SynthFlight) -> None:
    def nan_alpha(msg: Any) -> None:
        if _in_maneuver(msg, "AOA_SSA"):
            msg.AOA = math.nan

    res = extract_window(_telemetry(flight, nan_alpha), MANEUVER, v0_m_s=24.384)
    assert not res.ok and res.record is None
    assert any(r.startswith("alpha_rad:") for r in res.reasons), res.reasons
    assert not any(r.startswith("q_rad_s:") for r in res.reasons)


def test_saturated_elevator_is_refused_naming_the_signal(flight: SynthFlight) -> None:
    def saturate(msg: Any) -> None:
        if _in_maneuver(msg, "SERVO_OUTPUT_RAW"):
            msg.servo2_raw = 1000  # full deflection

    res = extract_window(_telemetry(flight, saturate), MANEUVER, v0_m_s=24.384)
    assert not res.ok
    assert any(r.startswith("delta_rad: at its limit") for r in res.reasons), res.reasons


class _Boot:
    def __init__(self, t_ms: int) -> None:
        self.time_boot_ms = t_ms


def test_a_vehicle_restart_is_told_from_late_packets() -> None:
    det = app.RebootDetector(drop_s=2.0, run=20)
    for k in range(501):  # 10 s at 50 Hz, with a packet 5 s late every 25
        det.feed(_Boot(k * 20 - (5000 if k % 25 == 24 else 0)))
    assert det.reason is None
    for k in range(19):  # the boot clock starts again from zero
        det.feed(_Boot(k * 20))
    assert det.reason is None  # not yet: 19 in a row
    det.feed(_Boot(400))
    assert det.reason is not None and "from 10.0 s to 0.4 s" in det.reason, det.reason


# -- never a written gain -----------------------------------------------------------------------
def _started_session() -> tuple[ses.Session, list[ses.Command]]:
    session = ses.Session(load_scenario(SCENARIO_DIR / "paper_baseline.toml").session_config())
    out = session.handle(ses.Start(0.0, BACKUP))
    for name, value in next(c for c in out if isinstance(c, ses.WriteGains)).values:
        out = session.handle(ses.ParamConfirmed(0.1, name, value))
    out = session.handle(ses.Tick(5.0))
    assert any(isinstance(c, ses.StartExcitation) for c in out)
    return session, out


def test_failed_estimates_never_write_a_new_gain() -> None:
    session, _ = _started_session()
    written: list[ses.Command] = []
    t = 20.0
    for _ in range(session.config.max_rejects + 1):
        written += session.handle(ses.ManeuverWindowReady(t, 0, t - 13.0, t))
        written += session.handle(ses.EstimateFailed(t + 0.1, 0, "DataError: alpha_rad: NaN"))
        written += session.handle(ses.Tick(t + 5.0))
        t += 30.0
    writes = [c for c in written if isinstance(c, (ses.WriteGains, ses.RevertGains))]
    assert all(isinstance(c, ses.RevertGains) for c in writes)  # only the restore
    assert [dict(c.values) for c in writes] == [dict(BACKUP)]
    assert session.state is ses.State.REVERTING


def test_the_driver_turns_an_extraction_error_into_a_failed_estimate(
        monkeypatch: pytest.MonkeyPatch) -> None:
    session, _ = _started_session()
    session.handle(ses.ManeuverWindowReady(20.0, 0, 7.0, 20.0))

    def broken(*_a: Any, **_k: Any) -> Any:
        raise DataError("signal alpha_rad is needed for a short-period record: not in the profile")

    monkeypatch.setattr(live_identify, "extract_window", broken)
    fed: list[ses.Event] = []
    driver = app.LiveDriver.__new__(app.LiveDriver)
    driver.session, driver.scenario, driver._queue = session, load_scenario(
        SCENARIO_DIR / "paper_baseline.toml"), []
    driver.tel = type("T", (), {"latest_time_s": 21.0})()
    driver.feed = fed.append  # type: ignore[method-assign,assignment]
    driver._identify(ses.Identify(0, None, 7.0, 20.0))  # must not raise
    assert len(fed) == 1 and isinstance(fed[0], ses.EstimateFailed)
    assert "alpha_rad" in fed[0].reason


# -- fuzz of the tlog reader --------------------------------------------------------------------
_SMALL = SynthConfig(duration_s=2.0, seed=3)


@pytest.fixture(scope="module")
def small_records() -> list[bytes]:
    return _records(synth_flight(_SMALL))


@settings(max_examples=60, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_the_tlog_reader_never_raises_and_keeps_untouched_packets(
        small_records: list[bytes], tmp_path: Path, data: st.DataObject) -> None:
    blob = bytearray(b"".join(small_records))
    starts = np.cumsum([0] + [len(r) for r in small_records])
    touched: set[int] = set()
    if data.draw(st.booleans(), label="edit"):  # one edit: the other records stay exact
        at = data.draw(st.integers(0, len(blob) - 1), label="at")
        kind = data.draw(st.sampled_from(["flip", "insert", "delete"]), label="kind")
        size = data.draw(st.integers(1, 40), label="size")
        rec = int(np.searchsorted(starts, at, side="right") - 1)
        end = int(np.searchsorted(starts, at + size, side="right") - 1)
        touched |= set(range(rec - 1, end + 2))  # a resync may lose a neighbour
        if kind == "flip":
            blob[at] ^= 1 << (size % 8)
        elif kind == "insert":
            blob[at:at] = data.draw(st.binary(min_size=size, max_size=size), label="junk")
        else:
            del blob[at:at + size]
    if data.draw(st.booleans(), label="truncate"):
        cut = data.draw(st.integers(0, len(blob)), label="cut")
        touched |= set(range(int(np.searchsorted(starts, cut, side="right") - 2),
                             len(small_records)))
        del blob[cut:]
    path = tmp_path / "fuzz.tlog"
    path.write_bytes(bytes(blob))
    reader = TlogReader(path)
    got = list(reader)  # never raises
    assert reader.stats.messages == len(got)
    assert all(e.msg.get_type() != "BAD_DATA" for e in got)
    # (a damaged stamp on the very first packet has nothing before it to be judged against)
    assert all(b.t_unix_s >= a.t_unix_s for a, b in zip(got[1:], got[2:], strict=False))
    kept = {bytes(e.msg.get_msgbuf()) for e in got}
    lost = [i for i in range(len(small_records))
            if i not in touched and small_records[i][8:] not in kept]
    assert not lost, f"untouched packets lost: {lost[:5]}"


class _Params:
    def __init__(self) -> None:
        self.writes: list[tuple[str, float]] = []

    def write(self, name: str, value: float) -> float:
        self.writes.append((name, value))
        return value


class _BrokenLink:
    """Its first receive after the writes fails (a socket error)."""

    target_system = 1
    link_timeout_s = 5.0
    link_ok = True  # the vehicle was heard within the link timeout

    def __init__(self) -> None:
        self.failed = False

    def add_listener(self, fn: Any) -> None:
        pass

    def check_link(self) -> None:
        pass

    def pump(self, seconds: float) -> int:
        if not self.failed:
            self.failed = True
            raise OSError("[Errno 101] Network is unreachable")
        return 0

    def recv(self, timeout_s: float = 0.0) -> None:
        return None  # nothing waiting (the driver reads its backlog before a write)


class _Journal:
    def record(self, *args: Any) -> None:
        pass


def test_an_error_in_the_driver_loop_restores_the_gains_first() -> None:
    sc = load_scenario(SCENARIO_DIR / "paper_baseline.toml")
    session = ses.Session(sc.session_config())
    params = _Params()
    tel = type("T", (), {"latest_time_s": 1.0, "params": {}})()
    driver = app.LiveDriver(_BrokenLink(), params, tel, session, _Journal(),  # type: ignore[arg-type]
                            sc, progress=lambda _s: None)
    outcome = driver.run(ses.Start(0.0, BACKUP))  # must not raise: the restore came first
    assert outcome.state == "aborted" and outcome.restored
    assert "OSError" in outcome.reason and "unreachable" in outcome.reason
    assert params.writes[-2:] == list(BACKUP)  # the last writes are the pre-session gains


def test_a_denied_retry_is_accepted_only_if_the_marker_shows_a_new_maneuver() -> None:
    from groundtune.core.signals import SignalSeries

    def driver_with(t: list[float], ids: list[float]) -> app.LiveDriver:
        driver = app.LiveDriver.__new__(app.LiveDriver)
        link = _BrokenLink()
        link.failed = True  # pumps fine
        driver.conn = link  # type: ignore[assignment]
        series = SignalSeries(np.array(t), np.array(ids))
        driver.tel = type("T", (), {"profile": type("P", (), {"sources": {"excitation_id": 0}}),
                                    "series": staticmethod(lambda _name: series)})()
        return driver

    # maneuver 3 started at 10.4 s, after the command went at 10.0 s: an earlier try got through
    assert driver_with([9.0, 9.5, 10.2, 10.4, 10.6], [0, 0, 0, 3, 3])._marker_started(10.0, 0.0)
    # maneuver 2 was still marked before the command: nothing new runs
    assert not driver_with([9.0, 9.5, 10.2, 10.4], [2, 2, 2, 2])._marker_started(10.0, 0.0)
    assert not driver_with([9.0, 10.2], [0, 0])._marker_started(10.0, 0.0)


def test_a_lost_excitation_ack_does_not_start_a_second_maneuver() -> None:
    from groundtune.core.signals import SignalSeries

    sent: list[tuple[Any, ...]] = []

    class _Link:
        target_system = target_component = 1
        link_ok = True  # the vehicle was heard within the link timeout
        mav = type("M", (), {"command_long_send": staticmethod(lambda *a: sent.append(a))})()

        def pump(self, seconds: float) -> int:
            return 0

        def recv(self, timeout_s: float = 0.0) -> None:
            return None

    def marker(_name: str) -> SignalSeries:  # maneuver 2 runs once the first try was sent
        ids = [1.0, 0.0, 2.0 if sent else 0.0]
        return SignalSeries(np.array([4.0, 9.0, 10.5]), np.array(ids))

    driver = app.LiveDriver.__new__(app.LiveDriver)
    driver.conn = _Link()  # type: ignore[assignment]
    driver.tel = type("T", (), {"profile": type("P", (), {"sources": {"excitation_id": 0}}),
                                "series": staticmethod(marker)})()
    driver._acks, driver._ack_times = [], []  # no ack ever comes back
    plan = load_scenario(SCENARIO_DIR / "paper_baseline.toml").session_config().excitation
    assert driver._command_excitation(plan, 10.0) is None
    assert len(sent) == 1  # not sent again: the vehicle's marker shows it running


def test_both_methods_find_the_synthetic_airframe_on_a_sparse_multisine(
        flight: SynthFlight) -> None:
    """The synthetic record's five sines leave most of its 27 record harmonics without input
    (two exactly empty): the frequency-response match leaves those out and starts from the
    well-excited ones (before: det A < 0), and both methods find the simulated short period
    (forward Euler at 400 Hz moves zeta ~2 % from the continuous model's, so the two methods
    are compared with each other and with the model to 3 %)."""
    k = (flight.t_s >= MANEUVER.t0_s) & (flight.t_s <= MANEUVER.t1_s)
    rec = ShortPeriodRecord(flight.t_s[k], *(flight.truth[n][k] for n in FIELDS), v0_m_s=24.384)
    cfg = SynthConfig()
    a = np.array([[cfg.za, 1.0], [cfg.ma, cfg.mq]])
    wn = float(np.sqrt(np.linalg.det(a)))
    model = np.array([-np.trace(a) / (2.0 * wn), wn])
    got = {m: np.asarray(identify(rec, IdentifyOptions(method=m)).metrics.values)
           for m in ("equation_error", "frequency_response")}
    assert np.allclose(got["frequency_response"], got["equation_error"], rtol=0.01), got
    assert np.allclose(got["frequency_response"], model, rtol=0.03), (got, model)
