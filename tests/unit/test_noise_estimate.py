"""Noise estimates that are right on unevenly or differently sampled data (issue 15, item 4).

The in-process SITL flies the paper's maneuver with its sensors at 20, 40 and 50 Hz (and at 50 Hz
with ArduPilot's every-fifth-slot-empty cadence); the white-noise sigma estimated from the
samples at their own times must be within 10 % of the SITL's configured sigma for alpha, q and
a_z. The spectral estimate on the same samples linearly resampled to the 50-Hz grid reads the
interpolation's smoothing as missing noise: it is shown here to be far off at 20 and 40 Hz, so
that the test can tell the two apart.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from groundtune.core.fourier import noise_order, white_noise_sigma, white_noise_sigma_at
from groundtune.core.maneuvers import Window, WindowChecks, extract
from groundtune.core.signals import SignalSeries
from groundtune.errors import DataError
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.config import DEFAULT_SENSOR_SIGMA
from sitl_bridge.server import make_simulation
from sitl_bridge.sim import fly_maneuver

SC = load_scenario(SCENARIO_DIR / "paper_baseline.toml")
NOISY = ("alpha_rad", "q_rad_s", "az_g")
SEEDS = (1, 2, 3)  # three maneuvers pooled: one 13-s maneuver at 20 Hz scatters ~8 %


def _records(rate_hz: float, noise: float = 1.0) -> list:  # type: ignore[type-arg]
    cfg = dataclasses.replace(sim_config(SC), sensor_rate_hz=rate_hz, noise_scale=noise)
    return [fly_maneuver(make_simulation(cfg, seed=s), SC.excitation_spec(), lead_s=1.5,
                         tail_s=1.5) for s in SEEDS]


def _pooled(estimates: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(estimates))))


def _ardupilot_cadence(t: np.ndarray) -> np.ndarray:
    return np.round(t * 50.0).astype(int) % 5 != 0


@pytest.mark.parametrize("rate_hz", [20.0, 40.0, 50.0, "50 with every fifth slot empty"])
def test_sigma_from_samples_at_their_own_times_is_within_10_percent(rate_hz: object) -> None:
    thin = isinstance(rate_hz, str)
    recs = _records(50.0 if thin else float(rate_hz))  # type: ignore[arg-type]
    for name in NOISY:
        est = []
        for r in recs:
            keep = _ardupilot_cadence(r.t_s) if thin else np.ones(r.t_s.size, bool)
            est.append(white_noise_sigma_at(r.t_s[keep], getattr(r, name)[keep]))
        ratio = _pooled(est) / DEFAULT_SENSOR_SIGMA[name]
        assert abs(ratio - 1.0) <= 0.10, (rate_hz, name, ratio)


def test_ten_hz_streams_need_the_higher_order_the_band_chooses() -> None:
    """A link budget's 10-Hz streams (every fifth 50-Hz sample): at order 4 the 2-Hz response
    leaks into q's estimate (1.45x its sigma measured); the order :func:`noise_order` picks for
    the 2-Hz band is within 10 % for alpha, q and a_z. Six maneuvers pooled."""
    recs = [fly_maneuver(make_simulation(sim_config(SC), seed=s), SC.excitation_spec(),
                         lead_s=1.5, tail_s=1.5) for s in range(1, 7)]
    order = noise_order(0.1, 2.0)
    assert order > 4
    for name in NOISY:
        est = {o: _pooled([white_noise_sigma_at(r.t_s[j::5], getattr(r, name)[j::5], o)
                           for j, r in enumerate(recs)]) / DEFAULT_SENSOR_SIGMA[name]
               for o in (4, order)}
        assert abs(est[order] - 1.0) <= 0.10, (name, est)
    q4 = _pooled([white_noise_sigma_at(r.t_s[j::5], r.q_rad_s[j::5], 4)
                  for j, r in enumerate(recs)]) / DEFAULT_SENSOR_SIGMA["q_rad_s"]
    assert q4 > 1.2  # what order 4 would have read: the test can tell them apart


def test_noise_order_keeps_order_4_at_20_hz_and_up_and_caps_at_the_largest() -> None:
    assert [noise_order(h, 2.0) for h in (0.02, 0.025, 0.05)] == [4, 4, 4]
    assert noise_order(0.1, 2.0) == 8
    assert noise_order(0.1, 1.0) == 4
    assert noise_order(1.0, 2.0) == 8  # nothing is good enough: the largest


@pytest.mark.parametrize("rate_hz", [20.0, 40.0])
def test_the_spectral_estimate_on_the_resampled_grid_is_far_off(rate_hz: float) -> None:
    for name in NOISY:
        est = []
        for r in _records(rate_hz):
            grid = r.t_s[0] + 0.02 * np.arange(int((r.t_s[-1] - r.t_s[0]) / 0.02) + 1)
            est.append(white_noise_sigma(np.interp(grid, r.t_s, getattr(r, name)), 0.02))
        assert _pooled(est) / DEFAULT_SENSOR_SIGMA[name] < 0.7, (rate_hz, name)


def test_a_noise_free_response_reads_as_almost_no_noise_even_at_20_hz() -> None:
    for r in _records(20.0, noise=0.0):
        for name in NOISY:
            assert white_noise_sigma_at(r.t_s, getattr(r, name)) < 0.1 * DEFAULT_SENSOR_SIGMA[name]


def test_the_window_record_carries_the_raw_noise_as_it_enters_the_grid() -> None:
    """20-Hz samples resampled to 50 Hz: the record's noise variance is sigma^2 x 2.5 (the
    in-band density of 20-Hz white noise, expressed per 50-Hz grid sample)."""
    rec = _records(20.0)[0]
    signals = {n: SignalSeries(rec.t_s, getattr(rec, n))
               for n in ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad")}
    res = extract(Window(float(rec.t_s[1]), float(rec.t_s[-2])), signals, v0_m_s=rec.v0_m_s,
                  checks=WindowChecks(band_hz=(0.2, 2.0)))
    assert res.record is not None and res.record.noise_var is not None
    for name, var in zip(NOISY, res.record.noise_var, strict=True):
        inside = signals[name].between(res.window.t0_s, res.window.t1_s)
        raw = white_noise_sigma_at(inside.t_s, inside.values)
        assert var == pytest.approx(2.5 * raw**2, rel=1e-6)


def test_samples_on_the_grid_keep_the_grid_estimate() -> None:
    rec = _records(50.0)[0]
    signals = {n: SignalSeries(rec.t_s, getattr(rec, n))
               for n in ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad")}
    res = extract(Window(float(rec.t_s[0]), float(rec.t_s[-1])), signals, v0_m_s=rec.v0_m_s)
    assert res.record is not None and res.record.noise_var is None


def test_bad_input_is_refused_naming_it() -> None:
    with pytest.raises(DataError, match="at least 10 samples"):
        white_noise_sigma_at(np.arange(5.0), np.zeros(5))
    with pytest.raises(DataError, match="strictly increasing"):
        white_noise_sigma_at(np.zeros(20), np.zeros(20))
