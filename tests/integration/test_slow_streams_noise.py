"""Honest bands from a link budget's 10-Hz streams (issue 15: the radio).

``--link-budget`` asks for the band signals at 10 Hz; the window is resampled onto the 50-Hz
grid (:func:`groundtune.core.maneuvers.extract`) and identified by the frequency response. The
grid's spectrum above the band then holds only the interpolation's smoothing, so a noise sigma
read from it is about a tenth of the truth: the identifier reported +-0.1-0.2 % (2 sigma) where
the estimates scattered by 1-5 % and the radio session ran to its budget. The record now
carries the noise estimated on the samples at their own times (``noise_var``, at the order
the band needs: :func:`groundtune.core.fourier.noise_order`) and the frequency response uses it.

Sign-paired maneuvers of the quick start (``paper_fr_pair``) at the paper's final gains on the
nonlinear SITL, each signal kept at 10 Hz with its own message phase: the reported sigma over
the scatter of the estimates, and the +-2 sigma coverage of the estimator-free truth
(``truth_at``). Measured, seeds 1-30: sigma/scatter 1.72 / 1.11 (zeta / omega_n), coverage 100
/ 97 % (all signals in one phase: 1.31 / 1.20, 97 / 93 %; seeds 1-40 of that: 1.28 / 1.29);
before the change 0.09 / 0.08 and 10 / 20 %. The 50-Hz record of the same flights: 1.01 / 1.15.
The sigma itself is the same whatever the phases (zeta 1.6 %, omega_n 2.1 %); the scatter of 30
estimates is itself uncertain by ~13 %. Conservative, not exact: linear interpolation
attenuates the transforms of stick and outputs alike by sinc^2(f h) (0.88 at 2 Hz for 10-Hz
samples), so the ratio keeps its value while the white density taken for its noise is the
unattenuated one (up to 1.3x the variance at the band's top).
"""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.identify import identify
from groundtune.core.maneuvers import Window, WindowChecks, extract
from groundtune.core.record import SIGNAL_FIELDS, ShortPeriodRecord
from groundtune.core.signals import SignalSeries
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.targets import truth_at
from groundtune.evaluation.variants import Variant
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.sim import Simulation, fly_maneuver

SC = load_scenario(SCENARIO_DIR / "paper_fr_pair.toml")
GAINS = (-0.124, 0.060)  # the paper's converged (SAS_KALPHA, SAS_KQ)
SEEDS = range(1, 31)
EVERY = 5  # 50 Hz -> 10 Hz
#: each signal's phase in 50-Hz slots: the state messages and the stick/servo messages apart
PHASE = {"alpha_rad": 0, "q_rad_s": 0, "az_g": 1, "eta_rad": 2, "delta_rad": 3}


def _flight(seed: int) -> ShortPeriodRecord:
    k_alpha, k_q = sim_gains(SC.gain_names, GAINS)
    sim = Simulation(sim_config(SC, k_alpha=k_alpha, k_q=k_q), seed=seed)
    exc = SC.excitation
    return fly_maneuver(sim, SC.excitation_spec(), lead_s=exc["lead_s"], tail_s=exc["tail_s"])


def _ten_hz(rec: ShortPeriodRecord) -> ShortPeriodRecord:
    signals = {n: SignalSeries(rec.t_s[PHASE[n]::EVERY].copy(), getattr(rec, n)[PHASE[n]::EVERY])
               for n in SIGNAL_FIELDS}
    res = extract(Window(float(rec.t_s[0]), float(rec.t_s[-1])), signals, v0_m_s=rec.v0_m_s,
                  checks=WindowChecks(band_hz=SC.identify_options().band_hz))
    assert res.record is not None, res.reasons
    assert res.record.noise_var is not None  # resampled: the raw samples' noise is carried
    return res.record


@pytest.fixture(scope="module")
def estimates() -> tuple[np.ndarray, np.ndarray]:
    opts = SC.identify_options()
    values, sigmas = [], []
    for seed in SEEDS:
        m = identify(_ten_hz(_flight(seed)), opts).metrics
        values.append(m.values)
        sigmas.append(np.sqrt(np.diag(m.cov)))
    return np.asarray(values), np.asarray(sigmas)


def test_the_reported_sigma_of_10_hz_streams_is_near_their_scatter(
        estimates: tuple[np.ndarray, np.ndarray]) -> None:
    values, sigmas = estimates
    ratio = np.sqrt(np.mean(sigmas**2, axis=0)) / values.std(axis=0, ddof=1)
    assert np.all(ratio >= 0.75) and np.all(ratio <= 2.0), ratio


def test_the_2_sigma_bands_of_10_hz_streams_cover_the_truth(
        estimates: tuple[np.ndarray, np.ndarray]) -> None:
    values, sigmas = estimates
    truth = np.asarray(truth_at(Variant(SC), GAINS, None)[0])
    cover = np.mean(np.abs(values - truth) <= 2.0 * sigmas, axis=0)
    assert np.all(cover >= 0.85), cover
