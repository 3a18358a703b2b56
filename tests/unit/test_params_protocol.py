"""The sans-I/O parameter client driven with events and a fake clock (no sockets)."""

from __future__ import annotations

import heapq
import math
import random
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.errors import ParamRejected, ParamTimeout
from groundtune.protocol.params import (
    INDEX_NONE,
    MavParamType,
    OpFailed,
    ParamClient,
    ParamError,
    ParamValue,
    ParamValueError,
    ReadAllDone,
    ReadDone,
    SendParamList,
    SendParamRead,
    SendParamSet,
    WriteConfirmed,
    decode_value,
    encode_value,
)

REAL32 = MavParamType.REAL32


def echo(name: str, value: float, ptype: int = REAL32, index: int = INDEX_NONE) -> ParamValue:
    return ParamValue(name, value, ptype, 10, index)


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def client(**kw: float) -> ParamClient:
    opts: dict[str, float] = {"timeout_s": 1.0, "tries": 3, "min_set_interval_s": 0.1}
    opts.update(kw)
    return ParamClient("c_cast", timeout_s=opts["timeout_s"], tries=int(opts["tries"]),
                       min_set_interval_s=opts["min_set_interval_s"])


def test_write_success_on_first_echo() -> None:
    c = client()
    c.write("SAS_KQ", 0.3, now_s=0.0)
    assert c.take_commands() == [SendParamSet("SAS_KQ", f32(0.3), REAL32)]
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=0.02)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed)
    assert res.tries == 1 and res.value == pytest.approx(0.3, rel=1e-6)
    assert not c.busy and c.next_deadline() is None


def test_lost_echo_then_retry_confirms() -> None:
    c = client()
    c.write("SAS_KQ", 0.3, now_s=0.0)
    assert len(c.take_commands()) == 1
    c.tick(0.99)
    assert c.take_commands() == [] and c.take_results() == []
    assert c.next_deadline() == pytest.approx(1.0)
    c.tick(1.0)
    assert c.take_commands() == [SendParamSet("SAS_KQ", f32(0.3), REAL32)]
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=1.05)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed) and res.tries == 2


def test_wrong_echo_value_resends_then_rejects() -> None:
    c = client()
    c.write("SAS_KALPHA", 2.0, now_s=0.0)
    c.take_commands()
    sent = 1
    t = 0.0
    while True:
        t += 0.2  # the vehicle keeps its old value
        c.receive(echo("SAS_KALPHA", 0.5), now_s=t)
        sent += len(c.take_commands())
        results = c.take_results()
        if results:
            break
    [res] = results
    assert isinstance(res, OpFailed) and isinstance(res.error, ParamRejected)
    assert res.error.name == "SAS_KALPHA" and res.error.value == 2.0
    assert "0.5" in res.error.reason
    assert sent == 3  # all tries used before rejecting


def test_wrong_echo_then_right_echo_confirms() -> None:
    c = client()
    c.write("SAS_KQ", 0.3, now_s=0.0)
    c.take_commands()
    c.receive(echo("SAS_KQ", 0.1), now_s=0.05)  # stale value from an earlier read
    assert c.take_commands() == []  # rate limit: not before 0.1 s
    c.tick(0.1)
    assert len(c.take_commands()) == 1
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=0.15)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed) and res.tries == 2


def test_param_error_rejects_at_once() -> None:
    c = client()
    c.write("NO_SUCH", 1.0, now_s=0.0)
    c.take_commands()
    c.receive(ParamError("NO_SUCH", -1, 1), now_s=0.01)
    [res] = c.take_results()
    assert isinstance(res, OpFailed) and isinstance(res.error, ParamRejected)
    assert "does not exist" in res.error.reason and res.error.name == "NO_SUCH"
    assert not c.busy


def test_param_error_is_never_waited_for() -> None:
    c = client()
    c.write("SAS_KQ", 0.3, now_s=0.0)
    c.take_commands()
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=0.01)
    assert isinstance(c.take_results()[0], WriteConfirmed)
    c.receive(ParamError("SAS_KQ", -1, 2), now_s=0.02)  # late error for nothing pending
    assert c.take_results() == [] and not c.busy


def test_timeout_after_n_tries() -> None:
    c = client(tries=3)
    c.write("SAS_KQ", 0.3, now_s=0.0)
    sends = []
    t = 0.0
    results = []
    while not results and t < 10.0:
        sends += c.take_commands()
        t += 0.05
        c.tick(t)
        results = c.take_results()
    assert len(sends) == 3
    [res] = results
    assert isinstance(res, OpFailed) and isinstance(res.error, ParamTimeout)
    assert res.error.tries == 3 and t == pytest.approx(3.0, abs=0.06)
    assert isinstance(res.error, TimeoutError)


def test_late_duplicate_echo_does_not_confirm_the_next_write() -> None:
    c = client()
    c.write("SAS_KQ", 0.3, now_s=0.0)
    c.take_commands()
    c.tick(1.0)  # echo lost; re-sent
    c.take_commands()
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=1.01)  # the first try's echo, late
    assert isinstance(c.take_results()[0], WriteConfirmed)
    c.write("SAS_KQ", 0.5, now_s=1.2)
    assert c.take_commands() == []  # the re-sent 0.3 may still be on its way: wait for it
    assert c.next_deadline() == pytest.approx(2.0)
    c.tick(2.0)
    assert len(c.take_commands()) == 1
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=2.01)  # late duplicates of the old echo
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=2.02)
    assert c.take_results() == []
    c.tick(2.1)
    assert len(c.take_commands()) == 1  # mismatch: sent again
    c.receive(echo("SAS_KQ", f32(0.5)), now_s=2.15)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed) and res.value == pytest.approx(0.5)


def test_other_names_are_not_held_by_the_settle_time() -> None:
    c = client(min_set_interval_s=0.1)
    c.write("A", 1.0, now_s=0.0)
    c.take_commands()
    c.receive(echo("A", 1.0), now_s=0.02)
    c.write("B", 2.0, now_s=0.05)
    c.tick(0.1)
    assert c.take_commands() == [SendParamSet("B", 2.0, REAL32)]


def test_echo_before_first_send_is_ignored() -> None:
    c = client(min_set_interval_s=0.5)
    c.write("A", 1.0, now_s=0.0)
    c.write("B", 2.0, now_s=0.0)  # queued behind A
    assert [cmd.name for cmd in c.take_commands() if isinstance(cmd, SendParamSet)] == ["A"]
    c.receive(echo("A", 1.0), now_s=0.1)
    c.receive(echo("B", 2.0), now_s=0.1)  # B not sent yet: must not count
    assert [type(r) for r in c.take_results()] == [WriteConfirmed]
    c.tick(0.5)
    assert c.take_commands() == [SendParamSet("B", 2.0, REAL32)]


def test_writes_are_rate_limited() -> None:
    c = client(min_set_interval_s=0.25)
    times: list[float] = []
    for i in range(4):
        c.write(f"P{i}", float(i), now_s=0.0)
    t = 0.0
    while c.busy and t < 5:
        for cmd in c.take_commands():
            assert isinstance(cmd, SendParamSet)
            times.append(t)
            c.receive(echo(cmd.name, cmd.wire_value), now_s=t + 0.01)
        t = round(t + 0.01, 6)
        c.tick(t)
    assert len(times) == 4
    assert min(b - a for a, b in zip(times, times[1:], strict=False)) >= 0.25 - 1e-9


def test_tolerance_is_relative() -> None:
    c = client()
    c.write("X", 1000.0, now_s=0.0)
    c.take_commands()
    c.receive(echo("X", 1000.05), now_s=0.01)  # 5e-5 relative: inside 1e-4
    assert isinstance(c.take_results()[0], WriteConfirmed)
    c.write("Y", 1.0e-6, now_s=1.0)
    c.take_commands()
    c.receive(echo("Y", 1.001e-6), now_s=1.01)  # 1e-3 relative: outside, although tiny
    assert c.take_results() == []


def test_read_one_and_retry() -> None:
    c = client()
    c.read("RC2_TRIM", now_s=0.0)
    assert c.take_commands() == [SendParamRead("RC2_TRIM", -1)]
    c.tick(1.0)
    assert c.take_commands() == [SendParamRead("RC2_TRIM", -1)]
    c.receive(ParamValue("RC2_TRIM", 1500.0, MavParamType.INT16, 10, 3), now_s=1.1)
    [res] = c.take_results()
    assert isinstance(res, ReadDone) and res.entry.value == 1500.0 and res.entry.index == 3


def test_read_timeout() -> None:
    c = client(tries=2)
    c.read("X", now_s=0.0)
    c.tick(1.0)
    c.tick(2.0)
    [res] = c.take_results()
    assert isinstance(res, OpFailed) and isinstance(res.error, ParamTimeout)


def test_read_all_re_requests_missing_indices() -> None:
    c = client()
    c.read_all(now_s=0.0)
    assert c.take_commands() == [SendParamList()]
    names = [f"P{i}" for i in range(5)]
    for i in (0, 1, 3):  # 2 and 4 lost
        c.receive(ParamValue(names[i], float(i), REAL32, 5, i), now_s=0.1 + 0.01 * i)
    c.tick(0.3)
    assert c.take_commands() == []
    c.tick(0.2 + 0.5)
    assert c.take_commands() == [SendParamRead("", 2), SendParamRead("", 4)]
    c.receive(ParamValue(names[2], 2.0, REAL32, 5, 2), now_s=0.8)
    c.receive(ParamValue("_HASH_CHECK", 0.0, MavParamType.UINT32, 5, 0), now_s=0.8)
    c.receive(ParamValue(names[4], 4.0, REAL32, 5, 4), now_s=0.81)
    [res] = c.take_results()
    assert isinstance(res, ReadAllDone) and res.count == 5
    assert {k: v.value for k, v in res.params.items()} == {n: float(i) for i, n in enumerate(names)}


def test_read_all_gives_up_with_timeout() -> None:
    c = client(tries=2)
    c.read_all(now_s=0.0)
    c.tick(1.0)
    assert c.take_commands() == [SendParamList(), SendParamList()]
    c.tick(2.0)
    [res] = c.take_results()
    assert isinstance(res, OpFailed) and isinstance(res.error, ParamTimeout)


def test_bytewise_int32_write_uses_bits_and_type() -> None:
    c = ParamClient("bytewise", min_set_interval_s=0.0)
    c.write("SYS_AUTOSTART", 4001, now_s=0.0, param_type=MavParamType.INT32)
    [cmd] = c.take_commands()
    assert isinstance(cmd, SendParamSet) and cmd.param_type == MavParamType.INT32
    assert struct.unpack("<i", struct.pack("<f", cmd.wire_value))[0] == 4001
    c.receive(ParamValue("SYS_AUTOSTART", cmd.wire_value, MavParamType.INT32, 9, 7), now_s=0.1)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed) and res.value == 4001.0


def test_c_cast_int_is_the_plain_float() -> None:
    assert encode_value("RC2_TRIM", 1500, MavParamType.INT16, "c_cast") == 1500.0
    assert decode_value(1500.0, MavParamType.INT16, "c_cast") == 1500.0


@pytest.mark.parametrize("value", [math.nan, math.inf, 1.5])
def test_unencodable_values_are_refused_locally(value: float) -> None:
    c = client()
    with pytest.raises(ParamValueError):
        c.write("RC2_TRIM", value, now_s=0.0, param_type=MavParamType.INT16)
    assert c.take_commands() == [] and not c.busy


@given(
    st.sampled_from(sorted(MavParamType.__dict__[k] for k in ("UINT8", "INT8", "UINT16",
                                                               "INT16", "INT32"))),
    st.integers(min_value=-(2**31), max_value=2**31 - 1),
)
def test_bytewise_round_trip(ptype: int, value: int) -> None:
    lo, hi = {1: (0, 255), 2: (-128, 127), 3: (0, 65535), 4: (-32768, 32767),
              6: (-(2**31), 2**31 - 1)}[ptype]
    value = lo + (value - lo) % (hi - lo + 1)
    wire = encode_value("P", value, ptype, "bytewise")
    bits = struct.pack("<f", wire)
    if (struct.unpack("<I", bits)[0] >> 23) & 0xFF == 0xFF:
        return  # NaN bit patterns are not guaranteed to survive a float round trip
    assert decode_value(wire, ptype, "bytewise") == value


def test_last_try_waits_its_full_timeout_for_a_late_matching_echo() -> None:
    c = client(tries=2)
    c.write("SAS_KQ", 0.3, now_s=0.0)
    c.take_commands()
    c.receive(echo("SAS_KQ", 0.1), now_s=0.05)  # mismatch: try again
    c.tick(0.1)
    assert len(c.take_commands()) == 1
    c.receive(echo("SAS_KQ", 0.1), now_s=0.15)  # a duplicate of the stale echo
    assert c.take_results() == [] and c.next_deadline() == pytest.approx(1.1)
    c.receive(echo("SAS_KQ", f32(0.3)), now_s=0.6)
    [res] = c.take_results()
    assert isinstance(res, WriteConfirmed) and res.tries == 2


class _LossyVehicle:
    """A vehicle behind a lossy link (delays < the client's timeout); time-stepped."""

    LIMIT = 1.0  # values beyond are refused: old value echoed, or PARAM_ERROR

    def __init__(self, rng: random.Random, drop: float, dup: float, max_delay_s: float) -> None:
        self.rng, self.drop, self.dup, self.max_delay = rng, drop, dup, max_delay_s
        self.values = {"K": 0.0, "J": 0.0}
        self.queue: list[tuple[float, int, str, object]] = []
        self.seq = 0

    def post(self, now: float, way: str, item: object) -> None:
        if self.rng.random() < self.drop:
            return
        for _ in range(2 if self.rng.random() < self.dup else 1):
            self.seq += 1
            heapq.heappush(self.queue, (now + self.rng.uniform(0, self.max_delay), self.seq,
                                        way, item))

    def apply(self, now: float, cmd: SendParamSet) -> None:
        if abs(cmd.wire_value) <= self.LIMIT:
            self.values[cmd.name] = f32(cmd.wire_value)
        elif self.rng.random() < 0.5:
            self.post(now, "down", ParamError(cmd.name, -1, 2))
            return
        self.post(now, "down", echo(cmd.name, self.values[cmd.name]))


@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.4), st.floats(0.0, 0.3))
def test_a_lossy_link_never_confirms_a_value_the_vehicle_does_not_hold(
    seed: int, drop: float, dup: float
) -> None:
    rng = random.Random(seed)
    veh = _LossyVehicle(rng, drop, dup, max_delay_s=0.25)
    c = ParamClient("c_cast", timeout_s=0.3, tries=4, min_set_interval_s=0.05)
    plan = [(rng.choice("KJ"), round(rng.uniform(-1.5, 1.5), 3)) for _ in range(6)]
    last_ok: dict[str, float | None] = {}
    t, step = 0.0, 0.005
    c.write(*plan[0], now_s=t)
    done = 0
    while done < len(plan) and t < 60.0:
        t += step
        while veh.queue and veh.queue[0][0] <= t:
            _, _, way, item = heapq.heappop(veh.queue)
            if way == "up":
                veh.apply(t, item)  # type: ignore[arg-type]
            else:
                c.receive(item, t)  # type: ignore[arg-type]
        c.tick(t)
        for cmd in c.take_commands():
            veh.post(t, "up", cmd)
        for res in c.take_results():
            name, value = plan[done]
            if isinstance(res, WriteConfirmed):
                assert abs(value) <= veh.LIMIT, "a refused value was confirmed"
                assert veh.values[name] == pytest.approx(res.value, rel=1e-6)
                assert res.value == pytest.approx(value, rel=1e-4)
                last_ok[name] = res.value
            else:
                assert isinstance(res, OpFailed)
                last_ok[name] = None  # unknown now
            done += 1
            if done < len(plan):
                c.write(*plan[done], now_s=t)
    assert done == len(plan)
    t_end = t + 1.0
    while veh.queue and veh.queue[0][0] <= t_end:  # let everything in flight land
        _, _, way, item = heapq.heappop(veh.queue)
        if way == "up":
            veh.apply(t_end, item)  # type: ignore[arg-type]
    for name, value in last_ok.items():
        if value is not None:  # nothing in flight may overwrite a confirmed value later
            assert veh.values[name] == pytest.approx(value, rel=1e-6)
