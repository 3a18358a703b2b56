"""LiveDriver._completed_window: a radio cut over the end of the excitation marker does not
stretch the maneuver's window past its planned length (the session used to wait for the
first marker sample after the cut, past the state's deadline, and time out); the window check
then judges the gap and the maneuver is flown again."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from groundtune.link._mav import new_codec
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.protocol import session as ses
from groundtune.session.app import LiveDriver

PLAN = ses.ExcitationPlan("multisine", 0.0175, 10.0, 0.2, 2.0, lead_s=1.5, tail_s=1.5,
                          sign_pair_gap_s=3.0)  # 1.5 + 10 + 3 + 10 + 1.5 = 26 s


def _driver(markers: list[tuple[float, int]]) -> Any:
    vehicle = new_codec(1, 1)
    tel = Telemetry(load_profile("sitl"))
    for t_s, value in markers:
        buf = vehicle.named_value_int_encode(int(round(t_s * 1e3)), b"EXC_ID", value).pack(vehicle)
        for msg in new_codec().parse_buffer(buf) or []:
            tel.feed(msg)
    drv = LiveDriver.__new__(LiveDriver)
    drv.tel, drv._streaming = tel, None
    drv.scenario = SimpleNamespace(excitation={"source": "onboard"})
    return drv


def _samples(t0: float, t1: float, value: int) -> list[tuple[float, int]]:
    return [(t0 + 0.1 * k, value) for k in range(int(round((t1 - t0) / 0.1)))]


def test_a_marker_end_lost_in_a_cut_ends_the_window_at_its_planned_length() -> None:
    markers = _samples(5.0, 10.0, 0) + _samples(10.0, 20.0, 1) + _samples(40.0, 42.0, 0)
    win = _driver(markers)._completed_window(9.9, PLAN)  # the cut: 20..40 s
    assert win is not None
    assert (win.t0_s, win.t1_s) == (8.5, 34.5)


def test_an_intact_marker_gives_its_own_window_once_it_has_ended() -> None:
    running = _samples(5.0, 10.0, 0) + _samples(10.0, 33.0, 1)
    assert _driver(running)._completed_window(9.9, PLAN) is None  # still exciting
    ended = running + _samples(33.0, 35.0, 0)
    win = _driver(ended)._completed_window(9.9, PLAN)
    assert win is not None and win.t0_s == 8.5 and abs(win.t1_s - 34.5) < 1e-9


def test_a_marker_whose_samples_have_not_come_back_after_a_cut_has_not_ended() -> None:
    """After a cut the other telemetry may arrive before the marker's next sample: its run
    is still on at its newest sample, so it ends by the plan, not at that sample."""
    markers = _samples(5.0, 10.0, 0) + _samples(10.0, 15.0, 1)  # cut from 15 s on
    drv = _driver(markers)
    drv.tel.latest_time_s = 30.0  # ATTITUDE after the cut, no marker sample yet
    assert drv._completed_window(9.9, PLAN) is None  # not at 15 + 1.5 s
    drv.tel.latest_time_s = 34.5
    win = drv._completed_window(9.9, PLAN)
    assert win is not None and (win.t0_s, win.t1_s) == (8.5, 34.5)
