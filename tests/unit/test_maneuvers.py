"""Maneuver windows and records, scored against the synthetic flight's known signals."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.maneuvers import (
    GAP_TOLERANCE_S,
    Window,
    WindowChecks,
    detect_stick_windows,
    explicit_windows,
    extract,
    resample,
    windows_from_markers,
)
from groundtune.core.record import SIGNAL_FIELDS
from groundtune.core.signals import SignalSeries
from groundtune.errors import DataError
from groundtune.link._mav import new_codec
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.testing.synth import SynthConfig, synth_flight

CFG = SynthConfig(duration_s=20.0, maneuvers=((3.0, 9.0), (12.0, 18.0)))
FLIGHT = synth_flight(CFG)
PROFILE = load_profile("sitl")


def _signals() -> dict[str, SignalSeries]:
    tel = Telemetry(PROFILE)
    codec = new_codec()
    for _, frame in FLIGHT.frames:
        tel.feed(codec.decode(bytearray(frame)))
    return tel.all_series()


SIGNALS = _signals()
CHECKS = WindowChecks(limits_rad=PROFILE.limits_rad)


def test_record_values_are_the_flown_signals() -> None:
    res = extract(Window(3.0, 9.0), SIGNALS, checks=CHECKS)
    assert res.ok and res.reasons == ()
    rec = res.record
    assert rec is not None and rec.t_s.size == 301 and rec.dt_s == pytest.approx(0.02)
    idx = np.searchsorted(FLIGHT.t_s, rec.t_s - 1e-9)
    truth = FLIGHT.truth
    np.testing.assert_allclose(rec.alpha_rad, truth["alpha_rad"][idx], atol=1e-7)
    np.testing.assert_allclose(rec.q_rad_s, truth["q_rad_s"][idx], atol=1e-7)
    np.testing.assert_allclose(rec.az_g, truth["az_g"][idx], atol=5e-4 + 1e-9)  # 1 mG steps
    quantum = math.radians(25.0) / 500.0
    np.testing.assert_allclose(rec.eta_rad, truth["eta_rad"][idx], atol=quantum / 2 + 1e-12)
    np.testing.assert_allclose(rec.delta_rad, truth["delta_rad"][idx], atol=quantum / 2 + 1e-12)
    assert rec.v0_m_s == pytest.approx(CFG.v0_m_s, rel=1e-6)


def test_marker_windows_bracket_the_excitations() -> None:
    wins = windows_from_markers(SIGNALS["excitation_id"], lead_s=1.0, tail_s=1.0)
    assert [w.label for w in wins] == ["EXC 1", "EXC 2"]
    for w, (t0, t1) in zip(wins, CFG.maneuvers, strict=True):
        assert w.t0_s == pytest.approx(t0 - 1.0, abs=0.1) and w.t1_s == pytest.approx(t1 + 1.0,
                                                                                     abs=0.1)


def test_stick_detection_finds_the_maneuvers() -> None:
    wins = detect_stick_windows(SIGNALS["eta_rad"], lead_s=1.0, tail_s=1.5)
    assert len(wins) == 2
    for w, (t0, t1) in zip(wins, CFG.maneuvers, strict=True):
        assert t0 - 1.1 <= w.t0_s <= t0 - 0.8 and t1 + 1.0 <= w.t1_s <= t1 + 1.6


def test_stick_detection_ignores_short_blips_and_merges_close_bursts() -> None:
    t = np.arange(0.0, 30.0, 0.02)
    eta = np.zeros_like(t)
    eta[(t > 2) & (t < 3)] = 0.05  # 1-s blip: too short
    eta[(t > 10) & (t < 13)] = 0.05
    eta[(t > 14) & (t < 17)] = -0.05  # 1-s pause: same maneuver
    wins = detect_stick_windows(SignalSeries(t, eta), lead_s=0.0, tail_s=0.0)
    assert len(wins) == 1 and wins[0].t0_s == pytest.approx(10.0, abs=0.03)
    assert wins[0].t1_s == pytest.approx(17.0, abs=0.03)


def _without(name: str, keep: np.ndarray) -> dict[str, SignalSeries]:
    s = SIGNALS[name]
    out = dict(SIGNALS)
    out[name] = SignalSeries(s.t_s[keep], s.values[keep])
    return out


def test_gap_is_refused_with_reason() -> None:
    t = SIGNALS["q_rad_s"].t_s
    res = extract(Window(3.0, 9.0), _without("q_rad_s", (t < 5.0) | (t > 5.3)), checks=CHECKS)
    assert not res.ok and any(r.startswith("q_rad_s: gap of 0.3") for r in res.reasons)


BAND = WindowChecks(limits_rad=PROFILE.limits_rad, band_hz=(0.2, 2.0))


def _thinned(keep: Callable[[str, np.ndarray], np.ndarray]) -> dict[str, SignalSeries]:
    """Every record signal with only the samples ``keep(name, t)`` selects."""
    out = dict(SIGNALS)
    for name in SIGNAL_FIELDS:
        s = SIGNALS[name]
        k = keep(name, s.t_s)
        out[name] = SignalSeries(s.t_s[k], s.values[k])
    return out


def test_dropout_without_gaps_is_accepted_when_judged_by_information() -> None:
    t = SIGNALS["alpha_rad"].t_s
    keep = np.arange(t.size) % 8 != 0  # 12.5 % lost, no gap longer than 0.04 s
    res = extract(Window(3.0, 9.0), _without("alpha_rad", keep), checks=BAND)
    assert res.ok, res.reasons
    assert res.dropout["alpha_rad"] == pytest.approx(0.125, abs=0.01)  # reported, not refused


def test_the_old_cadence_rule_is_still_available_on_request() -> None:
    t = SIGNALS["alpha_rad"].t_s
    keep = np.arange(t.size) % 8 != 0
    old = WindowChecks(limits_rad=PROFILE.limits_rad, max_dropout=0.05)
    res = extract(Window(3.0, 9.0), _without("alpha_rad", keep), checks=old)
    assert not res.ok and any("alpha_rad: 12." in r and "missing" in r for r in res.reasons)


def test_ardupilots_40_hz_in_50_hz_slots_is_accepted() -> None:
    """SCHED_LOOP_RATE 50 sends a 40-Hz stream as a 50-Hz cadence, every fifth slot empty."""
    res = extract(Window(3.0, 9.0),
                  _thinned(lambda _, t: np.round(t * 50.0).astype(int) % 5 != 0), checks=BAND)
    assert res.ok, res.reasons
    assert res.max_gap_s == pytest.approx(0.04, abs=1e-6)
    assert all(len(res.samples[n]) < 0.81 * len(SIGNALS[n].between(2.8, 9.2))
               for n in SIGNAL_FIELDS)  # the samples kept at their own times, none invented


@given(st.integers(0, 2**32 - 1))
def test_random_loss_of_20_percent_on_every_signal_is_accepted(seed: int) -> None:
    """Accepted unless the loss happened to leave a gap beyond the band's limit (ten losses in
    a row: about one example in 400), which is then the only reason given."""
    rng = np.random.default_rng(seed)
    signals = _thinned(lambda _, t: rng.random(t.size) >= 0.2)
    res = extract(Window(3.0, 9.0), signals, checks=BAND)
    limit = BAND.gap_limit_s()
    long_gaps = [n for n in SIGNAL_FIELDS
                 if np.max(np.diff(signals[n].between(3.0 - limit, 9.0 + limit).t_s))
                 > limit + GAP_TOLERANCE_S]
    if not long_gaps:
        assert res.ok, res.reasons
    else:
        assert not res.ok and all("gap of" in r for r in res.reasons), res.reasons
        assert {r.split(":")[0] for r in res.reasons} <= set(long_gaps), (res.reasons, long_gaps)


def test_a_burst_longer_than_the_band_allows_is_refused_naming_the_gap() -> None:
    res = extract(Window(3.0, 9.0), _thinned(lambda _, t: (t < 5.0) | (t > 6.0)), checks=BAND)
    assert not res.ok
    gaps = [r for r in res.reasons if "gap of 1.0" in r]
    assert len(gaps) == len(SIGNAL_FIELDS)
    assert all("at 4.98" in r and "2 Hz" in r and "limit 0.200 s" in r for r in gaps), gaps


def test_a_gap_just_inside_the_limit_is_accepted_and_just_outside_refused() -> None:
    inside = extract(Window(3.0, 9.0), _thinned(lambda _, t: (t < 4.99) | (t > 5.15)),
                     checks=BAND)  # 4.98 -> 5.16: 0.18 s
    outside = extract(Window(3.0, 9.0), _thinned(lambda _, t: (t < 4.99) | (t > 5.21)),
                      checks=BAND)  # 4.98 -> 5.22: 0.24 s
    assert inside.ok, inside.reasons
    assert not outside.ok and any("gap of 0.240" in r for r in outside.reasons)


def test_a_gap_of_exactly_the_limit_is_accepted_wherever_it_falls() -> None:
    """Ten 50-Hz steps (0.200 s, the limit at 2 Hz) missing is accepted and eleven (0.220 s)
    refused at every position: measured under MAVProxy on a loaded machine, 203.140 -> 203.340
    (0.20000000000001705 s in floats) was refused where 204.500 -> 204.700 was accepted."""
    t = np.round(np.arange(0.0, 20.0, 0.02), 3)  # whole-ms stamps, as time_boot_ms gives them
    steps = np.diff(t[(t > 3.5) & (t < 7.5)])
    assert np.any(steps * 10 > 0.2) and np.any(steps * 10 < 0.2)  # both roundings occur
    for start in np.arange(4.0, 6.0, 0.02):
        for n_steps, ok in ((10, True), (11, False)):
            keep = (t <= start + 1e-9) | (t >= start + 0.02 * n_steps - 1e-9)
            sig = {name: SignalSeries(t[keep], np.zeros(int(keep.sum()))) for name in SIGNAL_FIELDS}
            res = extract(Window(3.0, 9.0), sig, checks=BAND)
            gaps = [r for r in res.reasons if "gap of" in r]
            assert (not gaps) == ok, (start, n_steps, gaps)


def test_too_few_samples_per_excited_frequency_are_refused() -> None:
    sparse = WindowChecks(limits_rad=PROFILE.limits_rad, band_hz=(0.2, 2.0), max_gap_periods=1.0)
    # 5 Hz: no gap beyond the (relaxed) limit, but 30 samples for 11 frequencies in 6 s
    res = extract(Window(3.0, 9.0),
                  _thinned(lambda n, t: np.round(t * 50.0).astype(int) % 10 == 0
                           if n == "q_rad_s" else np.ones(t.size, bool)), checks=sparse)
    assert not res.ok
    assert any(r.startswith("q_rad_s: 3") and "11 excited frequencies" in r
               for r in res.reasons), res.reasons


def test_saturation_is_refused_with_reason() -> None:
    s = SIGNALS["delta_rad"]
    vals = s.values.copy()
    vals[(s.t_s > 4.0) & (s.t_s < 5.0)] = math.radians(25.0)
    signals = dict(SIGNALS, delta_rad=SignalSeries(s.t_s, vals))
    res = extract(Window(3.0, 9.0), signals, checks=CHECKS)
    assert not res.ok and any(r.startswith("delta_rad: at its limit") for r in res.reasons)


def test_window_outside_the_data_is_refused() -> None:
    res = extract(Window(15.0, 25.0), SIGNALS, checks=CHECKS)
    assert not res.ok and any("cover" in r for r in res.reasons)


def test_missing_airspeed_needs_v0() -> None:
    signals = {k: v for k, v in SIGNALS.items() if k != "airspeed_m_s"}
    assert not extract(Window(3.0, 9.0), signals).ok
    res = extract(Window(3.0, 9.0), signals, v0_m_s=20.0)
    assert res.record is not None and res.record.v0_m_s == 20.0


def test_explicit_windows_validate() -> None:
    assert explicit_windows([(1.0, 2.0)]) == [Window(1.0, 2.0, "explicit", "W1")]
    with pytest.raises(DataError, match="window 1: end 1.0 s must be after start 2.0 s"):
        explicit_windows([(2.0, 1.0)])


@given(st.floats(-5, 5), st.floats(-3, 3), st.floats(0.0, 0.9))
def test_resample_is_exact_for_lines(a: float, b: float, shift: float) -> None:
    t = np.sort(np.random.default_rng(0).uniform(0, 10, 200))
    grid = np.linspace(t[0] + shift * 0.1, t[-1] - 0.1, 50)
    np.testing.assert_allclose(resample(SignalSeries(t, a * t + b), grid), a * grid + b,
                               atol=1e-9)
