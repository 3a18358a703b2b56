"""The frequency-response method of :func:`groundtune.core.identify.identify`.

Outputs referenced to the stick (:mod:`.freqresp`), the LOES with its equivalent delay by the
weighted equivalent-system match (:mod:`.es_match`), metrics by the unscented transform
(:mod:`.metrics`), and the stick-to-elevator delay (:mod:`.delay`) beside the LOES delay, each
named for what it is. :func:`identify_frequency_response_pooled` identifies one LOES from
several records of the same maneuver at the same gains, pooled; flown with the stick sign
alternated (+u, -u: two maneuvers, or one maneuver holding both, cut into two windows) the
airframe's even-order response cancels (issue #14: on one 1° record it moves zeta by several
percent, with a sign that follows the stick's). Returns the same
:class:`~groundtune.core.identify_base.Identification` as the equation-error method, so the
strategies, journal and summary use either.

Its steps, public for the benches that re-run one of them (bench/structural_measured.py,
bench/preroll.py): :func:`record_responses` (the records' responses on one grid),
:func:`match_options` (the match's settings from the identification's) and
:func:`matched_loes` (the match as a LOES estimate).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from groundtune.core.delay import DelayEstimate
from groundtune.core.es_match import MatchOptions, MatchResult, match_loes_pooled
from groundtune.core.freqresp import FrequencyResponses, Samples, frequency_responses
from groundtune.core.identify_base import (
    Identification,
    IdentifyOptions,
    frequency_grid,
    stick_delay_of,
)
from groundtune.core.loes import THETA_NAMES, LoesEstimate, a_matrix, b_matrix
from groundtune.core.measured_reclose import measured_response_from
from groundtune.core.metrics import estimate_metrics
from groundtune.core.period import split_period
from groundtune.core.record import ShortPeriodRecord
from groundtune.core.sign_pair import split_sign_pair
from groundtune.errors import DataError, IdentificationError

__all__ = ["identify_frequency_response", "identify_frequency_response_paired",
           "identify_frequency_response_period", "identify_frequency_response_pooled",
           "record_responses", "match_options", "matched_loes"]


def identify_frequency_response(
    record: ShortPeriodRecord, options: IdentifyOptions
) -> Identification:
    """The frequency-response method (module docstring)."""
    return identify_frequency_response_pooled((record,), options)


def identify_frequency_response_paired(
    record: ShortPeriodRecord, options: IdentifyOptions
) -> Identification:
    """One record, a sign pair's two windows pooled when ``options.sign_pair_s`` is set, or
    the analysed period of a pre-rolled multisine when ``options.period_s`` is."""
    if options.period_s is not None:
        return identify_frequency_response_period(record, options)
    if options.sign_pair_s is None:
        return identify_frequency_response(record, options)
    return identify_frequency_response_pooled(split_sign_pair(record, options.sign_pair_s),
                                              options)


def identify_frequency_response_period(
    record: ShortPeriodRecord, options: IdentifyOptions
) -> Identification:
    """The pre-rolled multisine's period ``options.period_s`` (:mod:`.period`): its responses
    on the lines ``options.excited_hz``, referenced to the lead's trim and starting in the
    pre-roll's measured end state; the stick delay from the whole record.

    Raises
    ------
    DataError
        No ``period_s`` or ``excited_hz``, or the record does not hold the period.
    """
    if options.period_s is None or options.excited_hz is None:
        raise DataError("a pre-rolled period needs options.period_s and its lines excited_hz")
    before, period = split_period(record, options.period_s)
    lead = _responses_on((before,), options, np.asarray(options.excited_hz))[0]
    fr = _responses_of(period, options, None, lead)
    # the lead's trim and end state are the period's; not marked ``continues`` (a record of its
    # own, not a window chained onto the one before it in a pool)
    return _identified((replace(fr, continues=False),), record, options)


def identify_frequency_response_pooled(
    records: tuple[ShortPeriodRecord, ...], options: IdentifyOptions
) -> Identification:
    """One identification from several records of the same maneuver and gains, pooled.

    Fly the maneuver with the stick sign alternated (``+u``, ``-u``): the pooled match
    (:func:`.es_match.match_loes_pooled`) cancels the airframe's even-order response, which
    on one record at 1° biases zeta by several percent. The first record sets the grid; the
    stick delay, duration and sample interval reported are the first record's.

    Raises
    ------
    DataError
        No record, or the records' grids differ (different lengths).
    """
    if not records:
        raise DataError("no record to identify")
    return _identified(record_responses(records, options), records[0], options)


def _identified(frs: tuple[FrequencyResponses, ...], first: ShortPeriodRecord,
                options: IdentifyOptions) -> Identification:
    """The pooled match of ``frs``, its metrics and delays (``first``: the stick delay, the
    duration and sample interval reported)."""
    stick_delay = _stick_delay(first, options)
    start = options.tau_s  # the stick-to-elevator delay of a closed loop is no start (feedback)
    if start is not None:
        start = float(np.clip(start, 0.0, options.max_delay_s))
    match = match_loes_pooled(frs, match_options(options, start))
    loes = matched_loes(match)
    metrics = estimate_metrics(loes.theta, loes.cov, options.metric_set, alpha=options.ut_alpha,
                               beta=options.ut_beta, kappa=options.ut_kappa)
    delay = DelayEstimate(tau_s=match.tau_s, se_s=float(np.sqrt(max(match.cov[6, 6], 0.0))),
                          estimated=True, tau_start_s=float("nan") if start is None else start)
    return Identification(delay=delay, loes=loes, metrics=metrics, freq_hz=frs[0].freq_hz,
                          duration_s=first.duration_s, dt_s=first.dt_s, options=options,
                          method="frequency_response", stick_delay=stick_delay,
                          match_cost=match.cost,
                          measured=measured_response_from(match.freq_hz, match.response,
                                                          match.channels, options.band_hz,
                                                          first.v0_m_s))


def match_options(options: IdentifyOptions, tau_start_s: float | None = None) -> MatchOptions:
    """The :class:`~groundtune.core.es_match.MatchOptions` of the identification's settings,
    the delay started at ``tau_start_s`` (None: a grid over the window); the match's noise
    model is the covariance setting's (``"residual"``, ``"residual_local"``; any other
    ``"sensor"``)."""
    noise = (options.covariance if options.covariance in ("residual", "residual_local")
             else "sensor")
    return MatchOptions(max_delay_s=options.max_delay_s, tau_start_s=tau_start_s,
                        weighting=options.weighting, noise=noise,
                        terms=options.transient_terms, quadrature=options.quadrature,
                        phugoid=options.phugoid)


#: A record harmonic whose pooled input power is below this fraction of the largest carries
#: no frequency response (a sparse input's empty bins: G = Y / U would be leakage over ~0);
#: it is left out of the grid. The quick start's multisine records have 2.9 % at the least.
NO_INPUT_POWER_FRACTION = 0.005


def record_responses(records: tuple[ShortPeriodRecord, ...], options: IdentifyOptions
                     ) -> tuple[FrequencyResponses, ...]:
    """Each record's responses on the first record's grid, without the record harmonics that
    carry no input (:data:`NO_INPUT_POWER_FRACTION`; a given ``excited_hz`` grid is kept as
    it is)."""
    frs = _responses_on(records, options, None)
    if options.excited_hz is not None:
        return frs
    power = np.sum([np.abs(fr.input_f) ** 2 for fr in frs], axis=0)
    keep = power >= NO_INPUT_POWER_FRACTION * float(np.max(power))
    if np.all(keep):
        return frs
    if np.count_nonzero(keep) < 4:
        raise DataError(f"the stick excites only {np.count_nonzero(keep)} of the "
                        f"{keep.size} record harmonics in the band: no frequency response")
    return _responses_on(records, options, frs[0].freq_hz[keep])


def _responses_on(records: tuple[ShortPeriodRecord, ...], options: IdentifyOptions,
                  grid_hz: np.ndarray | None) -> tuple[FrequencyResponses, ...]:
    """Each record's responses on ``grid_hz`` (None: the first record's own grid). With
    ``options.phugoid`` a record that starts at the previous one's last sample (the second
    window of a sign pair) continues it (its trim, its end state:
    :attr:`.freqresp.FrequencyResponses.continues`), so that the phugoid the first half
    excited is carried into the second window."""
    out: list[FrequencyResponses] = []
    for k, record in enumerate(records):
        out.append(_responses_of(
            record, options, out[0].freq_hz if out else grid_hz,
            out[-1] if options.phugoid and k > 0 and _contiguous(records[k - 1], record)
            else None))
    return tuple(out)


def _responses_of(record: ShortPeriodRecord, options: IdentifyOptions,
                  grid_hz: np.ndarray | None, continues: FrequencyResponses | None
                  ) -> FrequencyResponses:
    """One record's responses (:func:`.freqresp.frequency_responses`); a record resampled from
    samples at their own times brings their noise (``noise_var``)."""
    series = {"q": record.q_rad_s, "az": record.az_g, "alpha": record.alpha_rad}
    t = record.t_s
    return frequency_responses(
        Samples(t, record.eta_rad), {c: Samples(t, series[c]) for c in options.channels},
        options.band_hz, record.v0_m_s, options.excited_hz, grid_hz=grid_hz,
        elevator=Samples(t, record.delta_rad),
        fed_back={"alpha": Samples(t, record.alpha_rad), "q": Samples(t, record.q_rad_s)},
        continues=continues, noise_var=_noise_var(record))


def _noise_var(record: ShortPeriodRecord) -> dict[str, float] | None:
    """The record's noise as estimated before it was resampled (None: taken on its grid)."""
    if record.noise_var is None:
        return None
    alpha, q, az = record.noise_var
    return {"alpha": alpha, "q": q, "az": az}


def _contiguous(previous: ShortPeriodRecord, record: ShortPeriodRecord) -> bool:
    """``record`` starts at ``previous``'s last sample (within a tenth of a sample interval)."""
    return bool(abs(float(record.t_s[0]) - float(previous.t_s[-1])) <= 0.1 * previous.dt_s)


def matched_loes(match: MatchResult) -> LoesEstimate:
    """The match as a :class:`LoesEstimate` (cov(theta) marginal over the fitted delay)."""
    a = a_matrix(match.theta)
    err = np.abs(match.response - match.model) ** 2
    fit = 1.0 - np.sum(err, axis=0) / np.sum(np.abs(match.response) ** 2, axis=0)
    poles = np.linalg.eigvals(a).astype(np.complex128)
    poles = poles[np.lexsort((-poles.real, -poles.imag))]
    return LoesEstimate(
        names=THETA_NAMES, theta=match.theta, cov=match.cov[:6, :6], a_matrix=a,
        b_matrix=b_matrix(match.theta), poles=poles, tau_s=match.tau_s,
        alpha_equation="frequency_response",
        r_squared=(float(fit[0]), float(fit[-1])),
        s2=(float(match.channel_cost[0]), float(match.channel_cost[-1])))


def _stick_delay(record: ShortPeriodRecord, options: IdentifyOptions) -> DelayEstimate | None:
    """The stick-to-elevator delay, or None when the elevator does not follow the stick."""
    try:
        grid_options = IdentifyOptions(band_hz=options.band_hz, max_delay_s=options.max_delay_s,
                                       coloured=options.coloured)
        return stick_delay_of(record, grid_options, frequency_grid(record, grid_options))
    except (IdentificationError, DataError):
        return None
