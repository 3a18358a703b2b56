"""protocol.flight_modes, protocol.stick_stream, protocol.flight_condition (sans-I/O)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.errors import ScenarioError
from groundtune.protocol.flight_condition import FlightCondition, check_condition
from groundtune.protocol.flight_modes import ModeChange, flight_mode, is_armed, mode_name
from groundtune.protocol.stick_stream import (
    RC_IGNORE_1_8,
    RC_IGNORE_9_18,
    StickStream,
    arduplane_demand_of_pwm,
    arduplane_pwm_of_demand,
    override_channels,
    px4_demand_of_x,
    px4_x_of_demand,
)

ARDU = {"RC2_MIN": 1100, "RC2_TRIM": 1500, "RC2_MAX": 1900, "RC2_DZ": 30, "RC2_REVERSED": 0,
        "PTCH_LIM_MAX_DEG": 20.0, "PTCH_LIM_MIN_DEG": -25.0, "RC_OVERRIDE_TIME": 3.0}
PX4 = {"FW_MAN_P_MAX": 30.0}


def test_mode_numbers_follow_the_notes() -> None:
    assert flight_mode("ardupilot", "fbwa").custom_mode == 5
    assert flight_mode("px4", "STABILIZED").custom_mode == 458752  # 7 << 16, observed
    assert flight_mode("px4", "MANUAL").custom_mode == 65536
    assert mode_name("px4", 458752) == "STABILIZED"
    assert mode_name("ardupilot", 0) == "MANUAL"
    assert is_armed(209) and not is_armed(65)


def test_unknown_mode_names_the_valid_ones() -> None:
    with pytest.raises(ScenarioError, match="FBWA"):
        flight_mode("ardupilot", "FBWX")
    with pytest.raises(ScenarioError, match="ardupilot, px4"):
        flight_mode("sitl_bridge", "SAS")


def test_mode_change_confirms_only_from_heartbeat_and_retries() -> None:
    change = ModeChange(flight_mode("ardupilot", "FBWA"), 0.0, retry_s=1.0, timeout_s=3.5)
    first = change.poll(0.0)
    assert first is not None and first.params == (1.0, 5.0, 0.0)
    assert change.poll(0.5) is None
    change.on_ack(0)
    change.on_heartbeat(0)  # still MANUAL: an ACCEPTED ack is not a confirmation
    assert change.status == "pending"
    again = change.poll(1.0)
    assert again is not None and again.attempt == 2
    change.on_heartbeat(5)
    assert change.status == "confirmed" and change.poll(2.0) is None


def test_mode_change_fails_after_timeout_with_reason() -> None:
    change = ModeChange(flight_mode("px4", "STABILIZED"), 10.0, retry_s=1.0, timeout_s=2.0)
    while change.poll(10.0 + change.attempts) is not None:
        change.on_ack(4)
    assert change.status == "failed"
    assert "STABILIZED" in change.reason and "[4" in change.reason


def test_override_channels_ignore_and_release_per_spec() -> None:
    vals = override_channels(2, 1700)
    assert len(vals) == 18 and vals[1] == 1700
    assert vals[0] == RC_IGNORE_1_8 and vals[9] == RC_IGNORE_9_18
    assert override_channels(2, None)[1] == 0
    assert override_channels(10, None)[9] == 65534


@given(st.floats(-0.99, 0.99))
def test_pwm_and_demand_are_inverse(frac: float) -> None:
    """The PWM sent for a demand reads back (RC_CHANNELS) as that demand, to PWM rounding."""
    demand = math.radians(frac * (20.0 if frac >= 0 else 25.0))
    pwm = arduplane_pwm_of_demand(demand, ARDU)
    back = float(arduplane_demand_of_pwm(np.array([pwm]), ARDU)[0])
    # one microsecond of RC is (limit / (half range - dead zone)) degrees
    assert back == pytest.approx(demand, abs=math.radians(25.0 / 370.0) * 0.51 + 1e-12)


def test_dead_zone_and_limits() -> None:
    assert arduplane_demand_of_pwm(np.array([1520.0]), ARDU)[0] == 0.0
    assert math.degrees(arduplane_demand_of_pwm(np.array([1900.0]), ARDU)[0]) == pytest.approx(20)
    assert math.degrees(arduplane_demand_of_pwm(np.array([1100.0]), ARDU)[0]) == pytest.approx(-25)
    rev = {**ARDU, "RC2_REVERSED": 1}
    assert arduplane_pwm_of_demand(math.radians(5.0), rev) < 1500


def test_px4_x_is_nose_down_positive() -> None:
    assert px4_x_of_demand(math.radians(15.0), PX4) == -500
    assert math.degrees(px4_demand_of_x(np.array([-500.0]), PX4)[0]) == pytest.approx(15.0)


def _signal() -> object:
    return generate(ExcitationSpec("multisine", math.radians(4.0), 5.0, 0.2, 2.0), 0.02)


def test_stream_paced_on_vehicle_time_then_released() -> None:
    sig = _signal()
    stream = StickStream("rc_override", sig, 100.0, ARDU, period_s=0.05, release_repeats=3)
    frames = [f for t in np.arange(100.0, 106.0, 0.01) if (f := stream.frame(float(t)))]
    live = [f for f in frames if not f.release]
    assert 95 <= len(live) <= 102  # 5 s at 20 Hz of vehicle time
    assert np.all(np.diff([f.t_s for f in frames]) >= 0.05 - 1e-9)
    assert [f.release for f in frames[-3:]] == [True] * 3 and frames[-1].values[1] == 0
    assert stream.finished and stream.frame(200.0) is None
    pwms = [f.values[1] for f in live]
    assert min(pwms) < 1450 and max(pwms) > 1550  # the excitation is in the channel


def test_stream_refuses_a_refresh_not_well_inside_the_timeout() -> None:
    with pytest.raises(ScenarioError, match="RC_OVERRIDE_TIME"):
        StickStream("rc_override", _signal(), 0.0, {**ARDU, "RC_OVERRIDE_TIME": 0.3},
                    period_s=0.05)
    with pytest.raises(ScenarioError, match="disables"):
        StickStream("rc_override", _signal(), 0.0, {**ARDU, "RC_OVERRIDE_TIME": 0.0})


def test_manual_control_holds_throttle_and_abort_releases() -> None:
    stream = StickStream("manual_control", _signal(), 0.0, PX4, throttle=620)
    f = stream.frame(1.0)
    assert f is not None and f.values[2] == 620
    end = stream.abort(1.5)
    assert end.release and end.values[0] == 0 and stream.finished


def test_condition_reasons_name_the_values() -> None:
    cond = FlightCondition(24.0, 300.0, 2.0, 30.0, math.radians(10.0))
    ok = check_condition(cond, airspeed_m_s=np.full(5, 24.5), altitude_m=np.full(5, 310.0),
                         roll_rad=np.full(5, 0.02))
    assert ok.ok and not ok.reasons
    bad = check_condition(cond, airspeed_m_s=np.full(5, 28.0), altitude_m=np.full(5, 250.0),
                          roll_rad=np.array([0.0, math.radians(15.0)]))
    assert not bad.ok and len(bad.reasons) == 3
    assert "28.0" in bad.reasons[0] and "250.0" in bad.reasons[1] and "15.0" in bad.reasons[2]
    none = check_condition(cond, airspeed_m_s=None, altitude_m=np.array([]), roll_rad=None)
    assert len(none.reasons) == 3
