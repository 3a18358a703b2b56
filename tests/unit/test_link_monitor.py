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
    mon, said = _monitor(minimum_bps=21_000)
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
