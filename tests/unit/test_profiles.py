"""Vehicle profiles: shipped TOML data, conversions against the documented mapping, refusals."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundtune.core.maneuvers import Window, extract
from groundtune.core.record import SIGNAL_FIELDS
from groundtune.errors import DataError, ScenarioError
from groundtune.link._mav import new_codec
from groundtune.link.profiles import available_profiles, load_profile
from groundtune.link.telemetry import Telemetry

SITL = load_profile("sitl")


def test_shipped_profiles_load() -> None:
    assert set(available_profiles()) >= {"sitl", "ardupilot_plane", "px4_fixedwing"}
    for name in available_profiles():
        assert load_profile(name).name == name


def test_sitl_conversions_follow_the_contract() -> None:
    p = {}  # defaults: 1000/1500/2000, 25 deg
    rad25 = math.radians(25.0)
    eta = SITL.convert("eta_rad", np.array([2000.0, 1000.0, 1750.0, 1500.0]), p)
    np.testing.assert_allclose(eta, [-rad25, rad25, -rad25 / 2, 0.0], atol=1e-15)
    delta = SITL.convert("delta_rad", np.array([1250.0]), p)
    np.testing.assert_allclose(delta, [rad25 / 2])  # below trim = trailing edge down
    np.testing.assert_allclose(SITL.convert("alpha_rad", np.array([5.0]), p), [math.radians(5)])
    np.testing.assert_allclose(SITL.convert("az_g", np.array([-1000.0]), p), [-1.0])
    src = {k: (v.message, v.field, v.time_field) for k, v in SITL.sources.items()}
    assert src["alpha_rad"] == ("AOA_SSA", "AOA", "time_usec")
    assert src["q_rad_s"] == ("ATTITUDE", "pitchspeed", "time_boot_ms")
    assert src["az_g"] == ("SCALED_IMU", "zacc", "time_boot_ms")
    assert src["eta_rad"] == ("RC_CHANNELS", "chan2_raw", "time_boot_ms")
    assert src["delta_rad"] == ("SERVO_OUTPUT_RAW", "servo2_raw", "time_usec")


def test_asymmetric_calibration_and_vehicle_values() -> None:
    p = {"RC2_MIN": 1100.0, "RC2_TRIM": 1400.0, "RC2_MAX": 2000.0, "STK_ELEV_MAX": 20.0}
    eta = SITL.convert("eta_rad", np.array([1100.0, 2000.0, 1700.0]), p)
    r = math.radians(20.0)
    np.testing.assert_allclose(eta, [r, -r, -r / 2])


def test_reversed_channel_flips_the_sign() -> None:
    ap = load_profile("ardupilot_plane")
    normal = ap.convert("delta_rad", np.array([1900.0]), {})
    flipped = ap.convert("delta_rad", np.array([1900.0]), {"SERVO2_REVERSED": 1.0})
    assert normal[0] == pytest.approx(-math.radians(25.0)) and flipped[0] == -normal[0]


def test_px4_has_no_alpha_and_refuses_naming_it() -> None:
    px4 = load_profile("px4_fixedwing")
    assert px4.param_encoding == "bytewise" and "alpha_rad" not in px4.sources
    with pytest.raises(DataError, match="alpha_rad.*px4_fixedwing.*angle-of-attack"):
        px4.require(SIGNAL_FIELDS)
    tel = Telemetry(px4)
    signals = {k: tel.series(k) for k in px4.sources}
    with pytest.raises(DataError, match="alpha_rad"):
        extract(Window(0.0, 10.0), signals, v0_m_s=20.0, missing=px4.missing)


def test_bad_profiles_are_refused_with_the_valid_choices(tmp_path: object) -> None:
    with pytest.raises(ScenarioError, match="valid: .*sitl"):
        load_profile("no_such_vehicle")
    from groundtune.link.signal_map import profile_from_dict

    with pytest.raises(ScenarioError, match="unknown key.*'colour'"):
        profile_from_dict({"name": "x", "colour": "red"})
    with pytest.raises(ScenarioError, match="unknown signal.*'beta'"):
        profile_from_dict({"name": "x", "signals": {"beta": {"message": "A", "field": "b"}}})
    with pytest.raises(ScenarioError, match="time 'time_ns' invalid"):
        profile_from_dict({"signals": {"q_rad_s": {"message": "A", "field": "b",
                                                   "time": "time_ns"}}})


def _pkt(codec: object, msg: object) -> object:
    return new_codec().decode(bytearray(msg.pack(codec)))  # type: ignore[attr-defined]


def test_telemetry_calibration_duplicates_foreign_and_wrap() -> None:
    vehicle, gcs = new_codec(1, 1), new_codec(255, 190)
    tel = Telemetry(SITL)
    tel.feed(_pkt(vehicle, vehicle.param_value_encode(b"RC2_TRIM", 1400.0, 4, 10, 1)))
    for ms, pwm in ((20, 1400), (40, 1900), (40, 1900), (30, 1650), (60, 0)):
        tel.feed(_pkt(vehicle, vehicle.rc_channels_encode(ms, 4, 1500, pwm, *([0] * 16), 255)))
    tel.feed(_pkt(gcs, gcs.rc_channels_encode(50, 4, 1500, 1000, *([0] * 16), 255)))
    eta = tel.series("eta_rad")
    np.testing.assert_allclose(eta.t_s, [0.02, 0.03, 0.04])  # sorted, duplicate and PWM 0 gone
    r = math.radians(25.0)
    np.testing.assert_allclose(eta.values, [0.0, -r * 250 / 600, -r * 500 / 600])
    assert tel.stats.foreign == 1
    for us in (2**32 - 20_000, 2**32 - 10, 5_000):
        tel.feed(_pkt(vehicle, vehicle.servo_output_raw_encode(us, 0, 1500, 1500, *([0] * 6))))
    t = tel.series("delta_rad").t_s
    np.testing.assert_allclose(np.diff(t), [0.01999, 0.00501], rtol=1e-9)


def test_a_marker_set_in_the_millisecond_of_its_periodic_zero_starts_the_window_there() -> None:
    """The SITL's excitation command sends EXC_ID = n at its own vehicle time, which can be that
    of the periodic EXC_ID = 0 sent just before (seen in a live session: the window then began
    at the next 10-Hz sample, 0.1 s late). At one vehicle time the last received sample is the
    vehicle's state; a time-less message (stamped with the latest time seen) keeps the first."""
    from groundtune.link.telemetry import find_windows

    vehicle = new_codec(1, 1)
    tel = Telemetry(SITL)
    for ms, value in ((9900, 0), (10000, 0), (10000, 2), (10100, 2), (10200, 2), (10210, 0)):
        tel.feed(_pkt(vehicle, vehicle.named_value_int_encode(ms, b"EXC_ID", value)))
    marker = tel.series("excitation_id")
    np.testing.assert_allclose(marker.t_s, [9.9, 10.0, 10.1, 10.2, 10.21])
    np.testing.assert_array_equal(marker.values, [0, 2, 2, 2, 0])
    (window,) = find_windows(tel, "markers", lead_s=1.5, tail_s=1.5)
    assert window.t0_s == pytest.approx(10.0 - 1.5) and window.t1_s == pytest.approx(10.21 + 1.5)
    for airspeed in (20.0, 21.0):  # VFR_HUD has no time: both at the marker's latest, 10.21 s
        tel.feed(_pkt(vehicle, vehicle.vfr_hud_encode(airspeed, airspeed, 0, 50, 0.0, 0.0)))
    speed = tel.series("airspeed_m_s")
    assert list(speed.t_s) == pytest.approx([10.21]) and list(speed.values) == [20.0]


def test_forget_before_bounds_the_buffers() -> None:
    vehicle = new_codec(1, 1)
    tel = Telemetry(SITL)
    for ms in range(0, 1000, 20):
        tel.feed(_pkt(vehicle, vehicle.attitude_encode(ms, 0, 0, 0, 0, ms / 1000, 0)))
    tel.forget_before(0.5)
    q = tel.series("q_rad_s")
    assert q.t_s[0] == pytest.approx(0.5) and len(q) == 25
    np.testing.assert_allclose(q.values, q.t_s, rtol=1e-6)


def test_a_bad_pwm_calibration_names_the_profile_signal_and_parameters(
        capsys: pytest.CaptureFixture[str]) -> None:
    # A SITL (ArduPilot-encoded) tlog read with the PX4 profile: the replay refuses it with one
    # error (the profile has no α, which the short-period windows need) ...
    from groundtune.cli import main
    from groundtune.errors import DataError
    from groundtune.link.profiles import load_profile

    tlog = Path(__file__).parents[2] / "examples" / "paper_session" / "flight.tlog"
    status = main(["replay", str(tlog), "--profile", "px4_fixedwing"])
    err = capsys.readouterr().err
    assert status == 2 and "px4_fixedwing" in err and "alpha" in err
    # ... and its bytewise decoding of the recorded RC2_* values (what PX4's decoding makes of
    # C-cast integers) is nonsense that must be one error saying where it came from
    profile = load_profile("px4_fixedwing")
    nonsense = {"RC2_MIN": 0.0, "RC2_TRIM": -32768.0, "RC2_MAX": 0.0}
    with pytest.raises(DataError) as info:
        profile.convert("eta_rad", np.array([1500.0]), nonsense)
    for word in ("profile 'px4_fixedwing'", "bytewise", "eta_rad", "RC_CHANNELS.chan2_raw",
                 "RC2_MIN = ", "RC2_TRIM = ", "RC2_MAX = "):
        assert word in str(info.value), (word, str(info.value))
