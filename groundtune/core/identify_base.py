"""The identifier's options, its result and the front end both methods share.

:class:`IdentifyOptions` (grid, delay, metric, covariance and method settings, validated on
construction), :class:`Identification` (delay, LOES, metrics, grid), :func:`frequency_grid`,
:func:`spectra_of` (trimmed transforms of a record) and :func:`stick_delay_of` (the
stick-to-elevator delay). The methods themselves are :func:`groundtune.core.identify.identify`
(equation error, and the dispatch) and :mod:`groundtune.core.identify_fr` (frequency response);
both import this module, neither imports the other's, so there is no cycle.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.core.delay import (
    DelayEstimate,
    cross_correlation_lag,
    estimate_delay,
    held_delay,
)
from groundtune.core.es_match import WEIGHTINGS
from groundtune.core.fourier import (
    finite_fourier,
    harmonic_grid,
    uniform_grid,
)
from groundtune.core.freqresp import OUTPUT_CHANNELS
from groundtune.core.loes import (
    ALPHA_EQUATIONS,
    COVARIANCES,
    LoesEstimate,
    LoesSpectra,
)
from groundtune.core.measured_reclose import MeasuredResponse
from groundtune.core.metrics import METRIC_SETS, MetricsEstimate
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError, ScenarioError

__all__ = [
    "IdentifyOptions",
    "Identification",
    "MIN_FREQUENCIES",
    "METHODS",
    "FloatArray",
    "ComplexPair",
    "frequency_grid",
    "spectra_of",
    "delay_of",
    "correlated_bins",
    "stick_delay_of",
]

FloatArray = NDArray[np.float64]

MIN_FREQUENCIES = 8  # fewest grid points accepted (6 parameters, 2 equations)
METHODS: tuple[str, ...] = ("equation_error", "frequency_response")


#: covariances only the frequency-response method has (:mod:`.es_match` noise models)
FR_COVARIANCES: tuple[str, ...] = ("residual_local",)

@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of :func:`identify`.

    Attributes
    ----------
    band_hz : (f_min, f_max) identification band [Hz].
    df_hz : grid step [Hz]; None for the harmonics of 1/T (independent bins, honest covariance).
    tau_s : hold the delay at this value [s]; None to estimate it.
    metric_set : a key of :data:`groundtune.core.metrics.METRIC_SETS`.
    alpha_equation : ``"az"`` (kinematic, default) or ``"alpha_dot"`` (see :mod:`.loes`).
    coloured : use the coloured-residual (HC3 sandwich) covariance (see :mod:`.regression`);
        the default, because the Monte Carlo (bench/identification_coverage.py) shows it
        calibrated (se/sd 0.95-1.06) where the conventional one is slightly optimistic for
        M_q, M_eta and zeta (0.87-0.91).
    eiv_correction : bias-compensate the regressions for the measurement noise of alpha and q,
        estimated from their spectra above half the Nyquist frequency (white noise assumed;
        see :mod:`.loes` and :func:`.fourier.white_noise_sigma`).
    covariance : ``"residual"`` (default, from the fit residuals: includes what the LOES cannot
        fit) or ``"sensor"`` (propagated from the estimated white sensor noise alone: the scatter
        over repeated maneuvers; see :mod:`.loes`). The frequency-response method honours both
        (:mod:`.es_match`): ``"sensor"`` carries the outputs' sensor noise and the fed-back
        sensors' noise through the identified closed loop (honest in calm air, optimistic in
        gusts); ``"residual"`` is the residuals' white power (3.4-4.7x the scatter in calm air);
        ``"residual_local"`` (frequency response only) their per-bin cross-power averaged over
        neighbouring bins, coloured like a gust response (:func:`.loop_noise.local_residual_cross`).
    trim_samples : samples averaged at the start of the record as the trim value. On the
        default 1/T grid the trim cancels exactly; on a ``df_hz`` grid a noisy trim biases the
        low-frequency bins, so average over the quiet lead there (e.g. 25 samples at 50 Hz).
    max_delay_s : largest lag searched by the cross-correlation start [s].
    propagate_tau : add the effect of the delay's standard error to cov(theta).
    ut_alpha, ut_beta, ut_kappa : unscented-transform parameters (see :mod:`.metrics`).
    method : ``"equation_error"`` (default here, the paper's) or ``"frequency_response"``
        (the scenario's default; see the module docstring).
    channels : outputs of the frequency-response match (``"q"`` with ``"az"`` and/or
        ``"alpha"``); q and a_z by default (no vane).
    excited_hz : the excitation's frequencies (a multisine's harmonics) for the frequency-
        response grid; None: the record harmonics k/T in the band.
    weighting : ``"log_grid"`` (the truth's cost) or ``"inverse_variance"`` (see :mod:`.es_match`).
    transient_terms : transient terms of the match (see :mod:`.es_match`).
    quadrature : ``"cells"`` or ``"spline"``: how the match's cost over the excited
        frequencies approximates the truth's log grid (see :class:`.es_match.MatchOptions`).
    phugoid : the match's end transient holds the phugoid's continuation (False: an airframe
        without one, e.g. a simulated 2-state LOES; see :func:`.es_transient.end_split`).
    sign_pair_s : ``(excitation start in the record, half T, gap)`` [s] of a sign-paired
        maneuver (:mod:`.sign_pair`); None for one signal. With ``frequency_response`` the
        record is cut into the two halves' windows and pooled; equation error ignores it and
        fits the whole record (both halves in one regression).
    period_s : ``(start of the analysed period in the record, T)`` [s] of a pre-rolled
        multisine (:mod:`.period`); None otherwise. With ``frequency_response`` the responses
        are taken on exactly that period (give its lines as ``excited_hz``), continuing the
        lead and pre-roll before it; equation error ignores it and fits the whole record.
    """

    band_hz: tuple[float, float] = (0.1, 2.0)
    df_hz: float | None = None
    tau_s: float | None = None
    metric_set: str = "zeta_wn"
    alpha_equation: str = "az"
    coloured: bool = True
    eiv_correction: bool = True
    covariance: str = "residual"
    trim_samples: int = 1
    max_delay_s: float = 0.5
    propagate_tau: bool = True
    ut_alpha: float = 1.0
    ut_beta: float = 2.0
    ut_kappa: float = 0.0
    method: str = "equation_error"
    channels: tuple[str, ...] = ("q", "az")
    excited_hz: tuple[float, ...] | None = None
    weighting: str = "log_grid"
    transient_terms: tuple[str, ...] = ("ends",)
    quadrature: str = "cells"
    phugoid: bool = False
    sign_pair_s: tuple[float, float, float] | None = None
    period_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ScenarioError(f"unknown identification method {self.method!r}; valid: "
                                f"{', '.join(METHODS)}")
        bad = [c for c in self.channels if c not in OUTPUT_CHANNELS]
        if bad or "q" not in self.channels or len(self.channels) < 2:
            raise ScenarioError(f"channels {self.channels!r}: need q and at least one of a_z, "
                                f"alpha; valid: {', '.join(OUTPUT_CHANNELS)}")
        if self.weighting not in WEIGHTINGS:
            raise ScenarioError(f"unknown weighting {self.weighting!r}; valid: "
                                f"{', '.join(WEIGHTINGS)}")
        f_min, f_max = self.band_hz
        if not (0.0 < f_min < f_max and np.isfinite(f_max)):
            raise ScenarioError(f"band must satisfy 0 < f_min < f_max, got {self.band_hz!r} Hz")
        if self.df_hz is not None and not (np.isfinite(self.df_hz) and self.df_hz > 0.0):
            raise ScenarioError(f"df_hz must be > 0 or None, got {self.df_hz!r}")
        if self.tau_s is not None and not (np.isfinite(self.tau_s) and 0.0 <= self.tau_s < 2.0):
            raise ScenarioError(f"tau_s must be in [0, 2) s or None, got {self.tau_s!r}")
        pair = self.sign_pair_s
        if pair is not None and not (len(pair) == 3 and pair[0] >= 0.0 and min(pair[1:]) > 0.0):
            raise ScenarioError(f"sign_pair_s must be (start >= 0, T > 0, gap > 0) s or None, "
                                f"got {pair!r}")
        period = self.period_s
        if period is not None and not (len(period) == 2 and min(period) > 0.0):
            raise ScenarioError(f"period_s must be (start > 0, T > 0) s or None, got {period!r}")
        if period is not None and pair is not None:
            raise ScenarioError("period_s (a pre-rolled multisine) and sign_pair_s (a sign pair) "
                                "exclude each other")
        if self.metric_set not in METRIC_SETS:
            raise ScenarioError(
                f"unknown metric set {self.metric_set!r}; valid: {', '.join(METRIC_SETS)}"
            )
        if self.alpha_equation not in ALPHA_EQUATIONS:
            raise ScenarioError(
                f"unknown alpha equation {self.alpha_equation!r}; "
                f"valid: {', '.join(ALPHA_EQUATIONS)}"
            )
        if self.covariance not in COVARIANCES + FR_COVARIANCES:
            raise ScenarioError(f"unknown covariance {self.covariance!r}; valid: "
                                f"{', '.join(COVARIANCES + FR_COVARIANCES)}")
        if self.covariance in FR_COVARIANCES and self.method != "frequency_response":
            raise ScenarioError(f"covariance {self.covariance!r} is the frequency-response "
                                f"method's; method is {self.method!r}")
        if self.trim_samples < 1:
            raise ScenarioError(f"trim_samples must be >= 1, got {self.trim_samples!r}")
        if not self.max_delay_s > 0.0:
            raise ScenarioError(f"max_delay_s must be > 0 s, got {self.max_delay_s!r}")


@dataclass(frozen=True)
class Identification:
    """Everything identified from one maneuver.

    Attributes
    ----------
    delay : equivalent delay stick -> elevator (held or estimated).
    loes : short-period LOES, theta with cov(theta), A, B, poles.
    metrics : gamma with R.
    freq_hz : (M,) the identification grid [Hz].
    duration_s : record span T [s].
    dt_s : sample interval [s].
    options : the options used.
    method : the method used (a key of :data:`METHODS`).
    stick_delay : the stick-to-elevator delay, reported beside the LOES equivalent delay by
        the frequency-response method (None when the elevator does not follow the stick with
        a delay; with equation error ``delay`` itself is that delay).
    match_cost : the frequency-response match's mismatch cost per point (None for equation
        error): small means the LOES describes the aircraft over the band.
    measured : the match's transient-corrected response of the fed-back states on the band
        (:class:`groundtune.core.measured_reclose.MeasuredResponse`; None for equation error),
        the structural mode's ``"measured"`` prediction.
    """

    delay: DelayEstimate
    loes: LoesEstimate
    metrics: MetricsEstimate
    freq_hz: FloatArray
    duration_s: float
    dt_s: float
    options: IdentifyOptions
    method: str = "equation_error"
    stick_delay: DelayEstimate | None = None
    match_cost: float | None = None
    measured: MeasuredResponse | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dictionary (lists and floats only)."""
        return {
            "tau_s": self.delay.tau_s,
            "tau_se_s": self.delay.se_s,
            "tau_estimated": self.delay.estimated,
            "delay_gain": self.delay.gain,
            "theta_names": list(self.loes.names),
            "theta": self.loes.theta.tolist(),
            "theta_se": np.sqrt(np.diag(self.loes.cov)).tolist(),
            "cov_theta": self.loes.cov.tolist(),
            "a_matrix": self.loes.a_matrix.tolist(),
            "b_matrix": self.loes.b_matrix.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in self.loes.poles],
            "r_squared": list(self.loes.r_squared),
            "metric_set": self.metrics.set_name,
            "gamma_names": list(self.metrics.names),
            "gamma": self.metrics.values.tolist(),
            "gamma_se": np.sqrt(np.diag(self.metrics.cov)).tolist(),
            "R": self.metrics.cov.tolist(),
            "freq_hz": [float(self.freq_hz[0]), float(self.freq_hz[-1]), int(self.freq_hz.size)],
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "options": asdict(self.options),
            "method": self.method,
            "delay_kind": ("loes_equivalent" if self.method == "frequency_response"
                           else "stick_to_elevator"),
            "stick_delay_s": None if self.stick_delay is None else self.stick_delay.tau_s,
            "stick_delay_se_s": None if self.stick_delay is None else self.stick_delay.se_s,
            "match_cost": self.match_cost,
        }


def frequency_grid(record: ShortPeriodRecord, options: IdentifyOptions) -> FloatArray:
    """The identification grid for a record (see the module docstring) [Hz]."""
    f_min, f_max = options.band_hz
    duration = record.duration_s
    if options.df_hz is None:
        grid = harmonic_grid(f_min, f_max, duration)
    else:
        grid = uniform_grid(f_min, f_max, options.df_hz)
    if grid.size < MIN_FREQUENCIES:
        raise DataError(
            f"record of {duration:.3g} s gives {grid.size} frequencies in the band "
            f"[{f_min}, {f_max}] Hz; need >= {MIN_FREQUENCIES} (a longer record, a wider band "
            "or a finer df)"
        )
    nyquist = 0.5 / record.dt_s
    if grid[-1] > nyquist:
        raise DataError(
            f"band top {grid[-1]:.6g} Hz is above the Nyquist frequency {nyquist:.6g} Hz of "
            f"dt = {record.dt_s:.6g} s"
        )
    return grid


def spectra_of(
    record: ShortPeriodRecord, freq_hz: FloatArray, trim_samples: int = 1
) -> tuple[LoesSpectra, ComplexPair]:
    """Trimmed transforms of the record (LOES signals, and (eta, delta) for the delay)."""
    signals = np.column_stack(
        [record.alpha_rad, record.q_rad_s, record.az_g, record.eta_rad, record.delta_rad]
    )
    trimmed = signals - np.mean(signals[:trim_samples], axis=0)
    spectra = finite_fourier(trimmed, record.dt_s, freq_hz)
    loes = LoesSpectra(
        freq_hz=np.asarray(freq_hz, dtype=np.float64),
        duration_s=record.duration_s,
        alpha=spectra[:, 0],
        q=spectra[:, 1],
        az=spectra[:, 2],
        eta=spectra[:, 3],
        alpha_ends=(float(trimmed[0, 0]), float(trimmed[-1, 0])),
        q_ends=(float(trimmed[0, 1]), float(trimmed[-1, 1])),
        v0_m_s=record.v0_m_s,
        eta_samples=trimmed[:, 3].copy(),
        dt_s=record.dt_s,
    )
    return loes, (spectra[:, 3], spectra[:, 4], trimmed[:, 3], trimmed[:, 4])


ComplexPair = tuple[NDArray[np.complex128], NDArray[np.complex128], FloatArray, FloatArray]


def delay_of(
    record: ShortPeriodRecord,
    options: IdentifyOptions,
    freq: FloatArray,
    stick: ComplexPair,
    bandwidth: int,
) -> DelayEstimate:
    """The held delay, or the estimate from stick and elevator."""
    if options.tau_s is not None:
        return held_delay(options.tau_s)
    eta_f, delta_f, eta_t, delta_t = stick
    start = cross_correlation_lag(eta_t, delta_t, record.dt_s, options.max_delay_s)
    return estimate_delay(
        eta_f,
        delta_f,
        freq,
        start,
        eta_samples=eta_t,
        dt_s=record.dt_s,
        coloured=options.coloured,
        bandwidth=bandwidth,
    )


def correlated_bins(duration_s: float, df_hz: float | None) -> int:
    """Neighbouring bins correlated with each bin: 0 on 1/T harmonics, ~2/(T df) finer."""
    if df_hz is None or df_hz * duration_s >= 0.99:
        return 0
    return int(np.ceil(2.0 / (duration_s * df_hz)))



def stick_delay_of(record: ShortPeriodRecord, options: IdentifyOptions,
                   freq: FloatArray) -> DelayEstimate:
    """The stick-to-elevator delay of a record on the grid ``freq`` (see :mod:`.delay`)."""
    _, stick = spectra_of(record, freq, options.trim_samples)
    return delay_of(record, options, freq, stick, 0)
