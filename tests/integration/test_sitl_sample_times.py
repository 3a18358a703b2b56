"""Each telemetry sample over loopback is the SITL's own sample at the vehicle time it is stamped.

The SITL records every sensor sample it takes (``Simulation.start_recording``: the physics
time and the state measured then) while it streams over UDP at mixed rates, an onboard
excitation playing so that every signal moves. The ground station's :class:`Telemetry`, fed
the received messages, must hold for each signal of the ``sitl`` profile only samples whose
stamp is the physics time of a recorded sample and whose value is that sample's, within the
message's resolution (float32, 1 mG, 1-us PWM). A stream decimated below the sensor rate
carries the newest sample at each of its ticks, stamped with that sample's time,
and the stick (RC_CHANNELS), the elevator (SERVO_OUTPUT_RAW) and the responses (ATTITUDE,
SCALED_IMU) are stamped by the same clock: a time shift between them, which the identifier's
fitted delay would not absorb, fails here.

Measured on the 10-Hz budget session of issue 15 (tests/e2e/test_tune_radio_link.py, seed 3,
two runs with the SITL's samples dumped): every stamp of q, a_z, the stick and the elevator
equal to the physics time of its sample (|dt| = 0), the values within their resolution; the
session's omega_n error is the 10-Hz estimate's error of seed 3's noise (fresh in-process
flights at each maneuver's gains with the same noise give -1.6 % against the live -1.5 %).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from sitl_bridge.server.client import UdpClient, serving

pytestmark = pytest.mark.integration

#: message -> requested rate [Hz]: the 50-Hz sensor rate, and streams decimated from it
RATES_HZ = {"ATTITUDE": 10.0, "SCALED_IMU": 10.0, "RC_CHANNELS": 50.0,
            "SERVO_OUTPUT_RAW": 20.0, "AOA_SSA": 50.0}
IDS = {"ATTITUDE": 30, "SCALED_IMU": 26, "RC_CHANNELS": 65, "SERVO_OUTPUT_RAW": 36,
       "AOA_SSA": 11020}
PWM_RAD = math.radians(25.0) / 500.0  # one PWM microsecond of the stick and of the elevator
#: signal -> (message, largest |received - SITL sample| the message's resolution allows)
SIGNALS = {
    "q_rad_s": ("ATTITUDE", 1e-6),  # float32 of ~0.1 rad/s
    "az_g": ("SCALED_IMU", 0.5e-3 + 1e-9),  # int16 mG
    "eta_rad": ("RC_CHANNELS", 0.5 * PWM_RAD + 1e-9),
    "delta_rad": ("SERVO_OUTPUT_RAW", 0.5 * PWM_RAD + 1e-9),
    "alpha_rad": ("AOA_SSA", 1e-6),  # float32 degrees
}
EXCITATION = 31010  # MAV_CMD_USER_1: multisine, 1 deg, 4 s, 0.5-2 Hz


@pytest.fixture(scope="module")
def flown() -> tuple[Telemetry, np.ndarray, dict[str, np.ndarray]]:
    client = UdpClient()
    with serving(client, speedup=10.0, seed=3) as server:
        assert client.wait_type("HEARTBEAT", 5.0) is not None
        server.sim.start_recording()
        for name, hz in RATES_HZ.items():
            client.set_interval(IDS[name], hz)
        client.command_long(EXCITATION, 0.0, 1.0, 4.0, 0.5, 2.0, 0.0, 0.0)
        msgs: list[Any] = []
        start = server.vehicle_time_s
        deadline = time.monotonic() + 30.0
        while server.vehicle_time_s < start + 6.0 and time.monotonic() < deadline:
            msgs += client.collect(0.1)
    client.close()
    samples = server.sim.stop_recording()
    tel = Telemetry(load_profile("sitl"))
    for msg in msgs:
        tel.feed(msg)
    t = np.array([s.t_s for s in samples])
    values = {n: np.array([getattr(s, n) for s in samples]) for n in SIGNALS}
    return tel, t, values


def _nearest(t: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the element of sorted ``t`` nearest to each of ``at``."""
    k = np.clip(np.searchsorted(t, at), 1, t.size - 1)
    return np.where(np.abs(t[k - 1] - at) < np.abs(t[k] - at), k - 1, k)


def _at_rate(tel: Telemetry, name: str, t_from: float) -> np.ndarray:
    """The signal's stamps after the stream's rate was set (its first period skipped)."""
    stamps = tel.series(name).t_s
    return stamps[stamps >= t_from]


@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_every_sample_is_the_sitl_sample_taken_at_its_stamp(
        flown: tuple[Telemetry, np.ndarray, dict[str, np.ndarray]], name: str) -> None:
    tel, t, values = flown
    series = tel.series(name)
    keep = (series.t_s >= t[0]) & (series.t_s <= t[-1])
    stamps, got = series.t_s[keep], series.values[keep]
    assert stamps.size >= 50, stamps.size
    k = _nearest(t, stamps)
    assert np.max(np.abs(t[k] - stamps)) <= 1e-6, name  # the stamp is a physics sample time
    tol = SIGNALS[name][1]
    err = np.abs(got - values[name][k])
    assert np.max(err) <= tol, (name, float(np.max(err)), tol)
    assert np.ptp(values[name][k]) > 20 * tol, name  # the excitation moved it: a real check


@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_a_decimated_stream_carries_the_newest_sample_of_each_tick(
        flown: tuple[Telemetry, np.ndarray, dict[str, np.ndarray]], name: str) -> None:
    """Sent at the multiples of its period, each message holds the newest sensor sample then
    (stamped with that sample's time, not the tick's: at 20 Hz over 50-Hz sensors the stamps
    step 40, 60, 40, ... ms), and no tick is skipped."""
    tel, t, _ = flown
    period = 1.0 / RATES_HZ[SIGNALS[name][0]]
    sensor_dt = float(np.median(np.diff(t)))
    stamps = _at_rate(tel, name, float(t[0]) + 2 * period)
    ticks = np.ceil(stamps / period - 1e-6) * period
    assert np.all(ticks - stamps < sensor_dt - 1e-6), name  # no newer sample before the tick
    assert np.allclose(np.diff(ticks), period, atol=1e-6), name


def test_stick_elevator_and_responses_share_the_stamps_of_one_physics_step(
        flown: tuple[Telemetry, np.ndarray, dict[str, np.ndarray]]) -> None:
    """At the 10-Hz ticks the 10-Hz responses, the 50-Hz stick and the 20-Hz elevator all hold
    a sample: the same instants, not one stream a sensor step behind another."""
    tel, t, _ = flown
    ticks = _at_rate(tel, "q_rad_s", float(t[0]) + 0.2)
    for name in ("az_g", "eta_rad", "delta_rad", "alpha_rad"):
        stamps = tel.series(name).t_s
        ticks_in = ticks[(ticks >= stamps[0]) & (ticks <= stamps[-1])]
        assert ticks_in.size >= 40, (name, ticks_in.size)
        assert np.max(np.abs(stamps[_nearest(stamps, ticks_in)] - ticks_in)) <= 1e-6, name
