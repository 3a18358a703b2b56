"""The frequency-response identifier's noise model in a closed loop (issue 14: honest bands).

A SAS that feeds noisy alpha and q back injects their sensor noise where the stick enters, so
the output noise referenced to the stick is ``n + G F``: coloured inside the band (on q several
times the white power below 1 Hz) and correlated across q and a_z. The white noise seen above
the band is then not the noise inside it; the identifier finds the feedback from the reported
elevator and carries the fed-back noise through the matched loop (:mod:`groundtune.core.freqresp`,
:mod:`groundtune.core.es_match`). Synthetic LOES records with exactly that loop check it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.core.loop_noise import feedback_coefficients
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

BAND = (0.2, 2.0)
GAINS = (-0.3, 0.1)  # (k_alpha, k_q) of delta = eta - k_alpha alpha_m - k_q q_m
THETA = closed_loop_theta(*GAINS)
DT_S = 0.02


def _closed_loop_record(rng: np.random.Generator, amp_deg: float = 1.0) -> ShortPeriodRecord:
    """The LOES driven by the stick plus the fed-back sensor noise, the noise on the outputs.

    The loop input is ``eta + F`` with ``F = -k_alpha n_alpha - k_q n_q`` (held between the
    50-Hz samples); the reported elevator is the command ``eta - k_alpha alpha_m - k_q q_m``.
    """
    noise = NoiseLevels()
    sig = generate(ExcitationSpec("multisine", math.radians(amp_deg), 10.0, *BAND), 0.001)
    lead, tail = 1.0, 1.0
    n = int(round((lead + float(sig.t_s[-1]) + tail) / DT_S)) + 1
    n_alpha = noise.alpha_rad * rng.standard_normal(n)
    n_q = noise.q_rad_s * rng.standard_normal(n)
    fed = -GAINS[0] * n_alpha - GAINS[1] * n_q
    fine_t = np.arange(int(round((n - 1) * DT_S / 0.001)) + 1) * 0.001  # the whole record
    stick_fine = np.interp(fine_t - lead, sig.t_s, sig.u_rad, left=0.0, right=0.0)
    held = fed[np.clip(np.floor(fine_t / DT_S + 1e-9).astype(int), 0, n - 1)]
    driven = replace(sig, t_s=fine_t, u_rad=stick_fine + held)
    rec = simulate_loes(THETA, TAU_TRUE_S, driven, dt_s=DT_S, lead_s=0.0, tail_s=0.0)
    stick = np.interp(rec.t_s - lead, sig.t_s, sig.u_rad, left=0.0, right=0.0)
    alpha_m, q_m = rec.alpha_rad + n_alpha, rec.q_rad_s + n_q
    return replace(rec, eta_rad=stick, alpha_rad=alpha_m, q_rad_s=q_m,
                   az_g=rec.az_g + noise.az_g * rng.standard_normal(n),
                   delta_rad=stick - GAINS[0] * alpha_m - GAINS[1] * q_m)


def test_bands_match_the_scatter_when_the_loop_colours_the_noise() -> None:
    """Over 80 seeded maneuvers the reported sigma of zeta and omega_n is 0.8-1.25 of the
    scatter and the +-2 sigma bands cover the truth >= 86 % (white-noise bands: sigma / scatter
    0.6 on zeta, coverage ~75 %)."""
    rng = np.random.default_rng(14)
    truth = zeta_omega_n(THETA)
    options = IdentifyOptions(band_hz=BAND, method="frequency_response", covariance="sensor")
    values, sigmas = [], []
    for _ in range(80):
        idn = identify(_closed_loop_record(rng), options)
        values.append(idn.metrics.values)
        sigmas.append(np.sqrt(np.diag(idn.metrics.cov)))
    v, s = np.asarray(values), np.asarray(sigmas)
    ratio = np.sqrt(np.mean(s**2, axis=0)) / np.std(v, axis=0, ddof=1)
    coverage = np.mean(np.abs(v - truth) <= 2.0 * s, axis=0)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    assert np.all(coverage >= 0.86), coverage


def test_the_feedback_is_found_in_the_elevator_and_absent_without_it() -> None:
    rec = _closed_loop_record(np.random.default_rng(3))
    states = {"alpha": rec.alpha_rad, "q": rec.q_rad_s}
    found = feedback_coefficients(rec.eta_rad, rec.delta_rad, states)
    assert abs(found["alpha"] + GAINS[0]) < 1e-3 and abs(found["q"] + GAINS[1]) < 1e-3
    open_loop = feedback_coefficients(rec.eta_rad, rec.eta_rad, states)
    assert all(abs(c) < 1e-9 for c in open_loop.values())  # no feedback: none found
    unrelated = feedback_coefficients(
        rec.eta_rad, np.random.default_rng(0).standard_normal(rec.t_s.size), states)
    assert unrelated == {}  # an elevator the stick and states do not explain: no loop model


def test_an_elevator_of_clean_states_carries_no_sensor_noise() -> None:
    """delta formed from the noise-free states (a filtered or estimated feedback), the sensor
    noise added to the recorded outputs only: no noise is fed back, so none is modelled."""
    sig = generate(ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND), 0.001)
    clean = simulate_loes(THETA, TAU_TRUE_S, sig, dt_s=DT_S, gains=GAINS)
    rec = add_noise(clean, NoiseLevels(delta_rad=0.0), np.random.default_rng(5))
    states = {"alpha": rec.alpha_rad, "q": rec.q_rad_s}
    assert feedback_coefficients(rec.eta_rad, rec.delta_rad, states) == {}


@settings(max_examples=25, deadline=None)
@given(k_alpha=st.floats(-0.5, 0.5), k_q=st.floats(-0.2, 0.2), lag=st.integers(0, 4),
       seed=st.integers(0, 2**16))
def test_feedback_coefficients_recover_any_delayed_sas(k_alpha: float, k_q: float, lag: int,
                                                       seed: int) -> None:
    """delta(t) = eta - k_alpha alpha_m - k_q q_m, delayed by ``lag`` samples, in any SAS."""
    rng = np.random.default_rng(seed)
    t = np.arange(600) * DT_S
    eta = np.sin(2.0 * np.pi * 0.7 * t) + 0.5 * np.sin(2.0 * np.pi * 1.3 * t + 1.0)
    alpha, q = rng.standard_normal(t.size), rng.standard_normal(t.size)
    command = eta - k_alpha * alpha - k_q * q  # white states: their noise is in the elevator
    delta = np.concatenate([np.zeros(lag), command[: t.size - lag]])
    found = feedback_coefficients(eta, delta, {"alpha": alpha, "q": q})
    assert abs(found.get("alpha", 0.0) + k_alpha) < 1e-4
    assert abs(found.get("q", 0.0) + k_q) < 1e-4
