"""The overload warning: MAVLink sequence gaps of real packed packets -> one clear advice."""

from __future__ import annotations

import random

from groundtune.link._mav import mavlink
from groundtune.session.link_health import LinkMonitor


def _stream(n: int, drop: float, seed: int = 0) -> list:
    """``n`` ATTITUDE packets packed by a vehicle encoder, a fraction ``drop`` lost, parsed
    back by a ground decoder."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ground = mavlink.MAVLink(None)
    ground.robust_parsing = True
    rng = random.Random(seed)
    out = []
    for i in range(n):
        buf = vehicle.attitude_encode(i * 20, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(vehicle)
        vehicle.seq = (vehicle.seq + 1) % 256  # as MAVLink.send does after packing
        if rng.random() < drop:
            continue
        out += ground.parse_buffer(buf) or []
    return out


def _monitor(**kw):
    said: list[str] = []
    return LinkMonitor(said.append, None, window_packets=300, grace_s=0.0, **kw), said


def test_loss_is_measured_and_advised_once():
    mon, said = _monitor(minimum_bps=1_000)  # the carried rate depends on this test's speed
    for msg in _stream(3000, 0.35):
        mon.feed(msg)
    assert 0.30 < mon.loss < 0.40
    assert len(said) == 1
    assert "losing 3" in said[0] and "--link-budget" in said[0]


def test_no_warning_on_a_clean_link_across_sequence_wraps():
    mon, said = _monitor()
    for msg in _stream(2000, 0.0):  # 2000 packets: the 8-bit sequence wraps 7 times
        mon.feed(msg)
    assert mon.lost == 0 and said == []


def test_budgeted_session_is_told_to_lower_the_budget():
    mon, said = _monitor(budgeted=True)
    for msg in _stream(2000, 0.2):
        mon.feed(msg)
    assert len(said) == 1 and "lower the link budget" in said[0]


def test_loss_during_the_grace_period_is_not_judged():
    said: list[str] = []
    mon = LinkMonitor(said.append, None, window_packets=300, grace_s=60.0)
    for msg in _stream(3000, 0.35):
        mon.feed(msg)
    assert mon.loss > 0.3 and said == []


class _Radio:
    """A vehicle at ``rate`` x real time sending 50 Hz ATTITUDE and 1 Hz SYSTEM_TIME through a
    link that delivers ``carried`` of the packets it is offered, queued: each packet waits
    behind the ones before it (the wall clock at arrival is what the monitor reads)."""

    def __init__(self, rate: float, carried: float, boot_unix_s: float = 1.8e9) -> None:
        self.rate, self.carried, self.boot = rate, carried, boot_unix_s
        self.vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.ground = mavlink.MAVLink(None)
        self.arrival = boot_unix_s

    def packets(self, n: int, seed: int = 0):
        rng = random.Random(seed)
        queue_free = self.boot
        for i in range(n):
            t_v = i * 0.02
            sent_wall = self.boot + t_v / self.rate
            if i % 50 == 0:
                msg = self.vehicle.system_time_encode(int((self.boot + t_v) * 1e6),
                                                      int(t_v * 1e3))
            else:
                msg = self.vehicle.attitude_encode(int(t_v * 1e3), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            buf = msg.pack(self.vehicle)
            self.vehicle.seq = (self.vehicle.seq + 1) % 256
            service = 0.02 / self.rate / self.carried  # the link's time per packet
            queue_free = max(queue_free, sent_wall) + service
            if self.carried < 1.0 and queue_free - sent_wall > 0.5:  # buffer full: dropped
                queue_free -= service
                continue
            if rng.random() < 0.01 and i % 50:
                continue  # a little ordinary loss
            self.arrival = queue_free
            yield from self.ground.parse_buffer(buf) or []


def _late_monitor(radio: _Radio, **kw):
    said: list[str] = []
    mon = LinkMonitor(said.append, None, window_packets=300, grace_s=0.0,
                      clock_rate=radio.rate, wall_clock=lambda: radio.arrival, **kw)
    return mon, said


def test_a_queue_in_the_radio_shows_as_late_samples_named_in_the_warning():
    radio = _Radio(rate=1.5, carried=0.5)  # half of the packets fit: the queue fills
    mon, said = _late_monitor(radio)
    for msg in radio.packets(4000):
        mon.feed(msg)
    assert mon.loss > 0.3 and len(said) == 1
    assert mon.late_s and 0.3 < mon.late_s[-1] <= 0.55, mon.late_s  # the 0.5-s buffer, full
    assert "arrive 0." in said[0] and "s late" in said[0] and "--link-budget" in said[0]


def test_a_link_with_room_delivers_on_time_at_any_clock_rate():
    for rate in (1.0, 20.0):
        radio = _Radio(rate=rate, carried=1.0)
        mon, said = _late_monitor(radio)
        for msg in radio.packets(3000):
            mon.feed(msg)
        assert mon.late_s and max(abs(x) for x in mon.late_s) <= 0.021, mon.late_s  # on the air
        assert said == []


def _reordered(packets: list, share: float, hold: int, seed: int = 1) -> list:
    """``share`` of the packets held back ``hold`` places (later ones overtake them)."""
    rng = random.Random(seed)
    out = list(packets)
    for i in range(len(out) - hold - 1, 0, -1):
        if rng.random() < share:
            out.insert(i + hold, out.pop(i))
    return out


def test_reordered_packets_are_not_counted_as_lost():
    """A packet overtaken by 60 others (a relay holding 10 % back 50 ms at 1 200 packets/s)
    is late, not a gap of 60 lost after it."""
    mon, said = _monitor()
    for msg in _reordered(_stream(3000, 0.0), 0.1, 60):
        mon.feed(msg)
    assert mon.loss < 0.02 and said == []
    lossy, _ = _monitor()
    for msg in _reordered(_stream(3000, 0.2), 0.1, 60):
        lossy.feed(msg)
    assert 0.15 < lossy.loss < 0.25
