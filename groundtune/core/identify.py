"""The identification pipeline: one maneuver record -> delay, LOES, metrics with covariances.

``identify(record, options)`` does, in order:

1. **Grid**: harmonics ``k / T`` of the record span ``T = t[-1] - t[0]`` inside ``band_hz``
   (default), or a uniform grid of step ``df_hz`` from ``band_hz[0]``. At least
   :data:`MIN_FREQUENCIES` points are required; ``f_max`` must not exceed ``1 / (2 dt)``.
2. **Trim removal per window**: each signal minus the mean of its first ``trim_samples``
   samples (default 1: the first sample; on a 1/T grid the trim cancels anyway).
3. **Fourier**: finite transforms with the cubic end correction (:mod:`.fourier`).
4. **Delay**: held at ``tau_s`` if given, else estimated from stick and elevator (:mod:`.delay`).
5. **LOES**: theta, cov(theta), A, B, poles (:mod:`.loes`); by default bias-compensated for the
   white noise of alpha and q (estimated from their spectra above half the Nyquist frequency)
   with the HC3 coloured-residual covariance, the settings the Monte Carlo of
   ``bench/identification_coverage.py`` shows unbiased and calibrated.
6. **Metrics**: gamma(theta) and R by the unscented transform (:mod:`.metrics`).

Deterministic, and well defined on noise-free data (the SITL's truth oracle runs it so).

That is the ``"equation_error"`` method (the paper's). ``method = "frequency_response"``
instead identifies from the outputs referenced to the stick (:mod:`.freqresp`: q and a_z by
default, alpha optional, so no vane is needed) and fits the LOES with its equivalent delay by
the weighted equivalent-system match (:mod:`.es_match`, the truth's cost); the delay is then
always fitted with the LOES (a held ``tau_s`` only starts its search, else a grid over
``[0, max_delay_s]`` does), and the stick-to-
elevator delay (:mod:`.delay`, when the elevator follows the stick) is reported beside it as
``stick_delay``. Both methods return the same :class:`Identification`. Its covariance uses
the white sensor noise of the outputs (``noise = "sensor"`` of :mod:`.es_match`, whatever
``covariance`` says): by Monte Carlo (tests/unit/test_es_match.py, 120 runs) its +-2 sigma
bands cover zeta and omega_n 93-98 % with z-score sd 1.00-1.02, where the fit-residual
convention was optimistic (sd 1.33-1.38, coverage 86 %).
"""

from __future__ import annotations

import numpy as np

from groundtune.core.delay import DelayEstimate
from groundtune.core.fourier import white_noise_sigma
from groundtune.core.identify_base import (
    METHODS,
    MIN_FREQUENCIES,
    Identification,
    IdentifyOptions,
    correlated_bins,
    delay_of,
    frequency_grid,
    spectra_of,
    stick_delay_of,
)
from groundtune.core.identify_fr import identify_frequency_response_paired
from groundtune.core.loes import (
    LoesEstimate,
    SensorNoise,
    fit_short_period,
)
from groundtune.core.metrics import MetricsEstimate, estimate_metrics
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import IdentificationError

__all__ = [
    "IdentifyOptions",
    "Identification",
    "DelayEstimate",
    "LoesEstimate",
    "MetricsEstimate",
    "identify",
    "frequency_grid",
    "spectra_of",
    "MIN_FREQUENCIES",
    "METHODS",
    "stick_delay_of",
]


_DEFAULT_OPTIONS = IdentifyOptions()


def identify(
    record: ShortPeriodRecord, options: IdentifyOptions = _DEFAULT_OPTIONS
) -> Identification:
    """Identify delay, short-period LOES and metrics from one maneuver record.

    Parameters
    ----------
    record : the maneuver (uniform grid, SI units, ``az_g`` in g).
    options : grid, delay, metric and covariance settings.

    Returns
    -------
    Identification

    Raises
    ------
    DataError
        The record is too short for the band, or the band exceeds Nyquist.
    IdentificationError
        Singular regression, no stick power, or metrics undefined (det A <= 0).
    """
    if options.method == "frequency_response":
        return identify_frequency_response_paired(record, options)
    freq = frequency_grid(record, options)
    bandwidth = correlated_bins(record.duration_s, options.df_hz)
    spectra, (eta_f, delta_f, eta_t, delta_t) = spectra_of(record, freq, options.trim_samples)
    if not np.any(np.abs(eta_f) > 0.0):
        raise IdentificationError(
            f"the stick (eta) has no power in the band {options.band_hz[0]:g}-"
            f"{options.band_hz[1]:g} Hz: the record has no excitation")
    delay = delay_of(record, options, freq, (eta_f, delta_f, eta_t, delta_t), bandwidth)
    loes = fit_short_period(
        spectra,
        delay.tau_s,
        tau_se_s=delay.se_s if options.propagate_tau else 0.0,
        alpha_equation="az" if options.alpha_equation == "az" else "alpha_dot",
        coloured=options.coloured,
        bandwidth=bandwidth,
        noise=_sensor_noise(record) if _needs_noise(options) else None,
        eiv=options.eiv_correction,
        covariance=options.covariance,
    )
    metrics = estimate_metrics(
        loes.theta,
        loes.cov,
        options.metric_set,
        alpha=options.ut_alpha,
        beta=options.ut_beta,
        kappa=options.ut_kappa,
    )
    return Identification(
        delay=delay,
        loes=loes,
        metrics=metrics,
        freq_hz=freq,
        duration_s=record.duration_s,
        dt_s=record.dt_s,
        options=options,
    )


def _needs_noise(options: IdentifyOptions) -> bool:
    return options.eiv_correction or options.covariance == "sensor"


def _sensor_noise(record: ShortPeriodRecord) -> SensorNoise:
    """White-noise variances of alpha, q, a_z: from the samples at their own times when the
    record carries them (``noise_var``), else from their spectra above Nyquist/2."""
    dt = record.dt_s
    if record.noise_var is not None:
        a_var, q_var, z_var = record.noise_var
        return SensorNoise(alpha_var=a_var, q_var=q_var, az_var=z_var,
                           bin_scale=dt * dt * record.t_s.size)
    return SensorNoise(
        alpha_var=white_noise_sigma(record.alpha_rad, dt) ** 2,
        q_var=white_noise_sigma(record.q_rad_s, dt) ** 2,
        az_var=white_noise_sigma(record.az_g, dt) ** 2,
        bin_scale=dt * dt * record.t_s.size,
    )
