"""Prototype (issue 14): a periodic pre-roll before the analysed multisine period.

Instead of zero stick during the lead, the stick plays the last ``preroll_s`` of the same
periodic multisine, then one full period ``T``, then zero for the tail. A quiet head of
``HEAD_S`` (zero stick) before the pre-roll gives the trim values. The frequency response is
taken on exactly the period ``[head + preroll, head + preroll + T]``: the multisine's lines
are DFT bins of it, and with the short-period transient of the pre-roll's start decayed the
window is near periodic steady state, so the ends transient ``x(0) - x(T)`` is small and the
even-order response of an odd multisine falls on its unexcited even lines. The period is
identified as a record that continues the head + pre-roll window
(:attr:`groundtune.core.freqresp.FrequencyResponses.continues`): referenced to the head's
trim, starting in the pre-roll's measured end state.

Used by ``bench/invariance.py --preroll`` and ``bench/invariance_noise.py --preroll``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from groundtune.core.delay import DelayEstimate
from groundtune.core.es_match import match_loes_pooled
from groundtune.core.excitation import ExcitationSpec, generate, multisine_frequencies
from groundtune.core.freqresp import FrequencyResponses, Samples, frequency_responses
from groundtune.core.identify_base import Identification, IdentifyOptions
from groundtune.core.identify_fr import match_options, matched_loes
from groundtune.core.metrics import estimate_metrics
from groundtune.core.record import ShortPeriodRecord
from sitl_bridge.config import SimConfig

HEAD_S = 0.3  # quiet head before the pre-roll [s] (> the 0.2-s trim span, on the 50-Hz grid)


def fly_preroll(cfg: SimConfig, spec: ExcitationSpec, preroll_s: float, tail_s: float,
                sign: float = 1.0, seed: int = 0) -> tuple[ShortPeriodRecord, float]:
    """One maneuver: head, the period's last ``preroll_s``, one period, ``tail_s``; the record
    and the analysed period's start in it [s]."""
    from bench.invariance import record_of  # the bench's record of a Simulation
    from sitl_bridge.sim import Simulation

    sim = Simulation(cfg, seed=seed)
    dt = 1.0 / cfg.integration_rate_hz
    u = np.asarray(generate(spec, dt).u_rad)  # one period, u[0] = u[-1] = 0
    n, m = u.size - 1, int(round(preroll_s / dt))
    stick = sign * np.concatenate([u[n - m:n], u])
    sim.start_recording()
    sim.advance(HEAD_S)
    sim.start_input(np.arange(stick.size) * dt, stick)
    sim.advance(m * dt + spec.duration_s + tail_s)
    return record_of(sim, sim.stop_recording()), HEAD_S + m * dt


def _cut(rec: ShortPeriodRecord, t0_s: float, t1_s: float) -> ShortPeriodRecord:
    from bench.invariance import window

    return window(rec, t0_s, t1_s - t0_s)


def period_response(rec: ShortPeriodRecord, start_s: float, spec: ExcitationSpec,
                    options: IdentifyOptions) -> FrequencyResponses:
    """The responses on the multisine's lines over the period ``[start, start + T]``,
    continuing the head + pre-roll window (its trim, its end state)."""
    lines = tuple(float(f) for f in multisine_frequencies(spec))
    out: list[FrequencyResponses] = []
    for part in (_cut(rec, 0.0, start_s), _cut(rec, start_s, start_s + spec.duration_s)):
        t = part.t_s
        series = {"q": part.q_rad_s, "az": part.az_g, "alpha": part.alpha_rad}
        out.append(frequency_responses(
            Samples(t, part.eta_rad), {c: Samples(t, series[c]) for c in options.channels},
            options.band_hz, part.v0_m_s, lines, grid_hz=np.array(lines),
            elevator=Samples(t, part.delta_rad),
            fed_back={"alpha": Samples(t, part.alpha_rad), "q": Samples(t, part.q_rad_s)},
            continues=out[-1] if out else None))
    # its start values and trim are the pre-roll's; not marked ``continues``, so that a pool of
    # several periods does not chain one period's transient onto another's end
    return replace(out[1], continues=False)


def identify_periods(flights: tuple[tuple[ShortPeriodRecord, float], ...],
                     spec: ExcitationSpec, options: IdentifyOptions) -> Identification:
    """One identification from the analysed periods of one or more pre-rolled maneuvers
    (pooled, as :func:`groundtune.core.identify_fr.identify_frequency_response_pooled`)."""
    frs = tuple(period_response(rec, start, spec, options) for rec, start in flights)
    match = match_loes_pooled(frs, match_options(options))
    loes = matched_loes(match)
    metrics = estimate_metrics(loes.theta, loes.cov, options.metric_set, alpha=options.ut_alpha,
                               beta=options.ut_beta, kappa=options.ut_kappa)
    delay = DelayEstimate(tau_s=match.tau_s, se_s=float(np.sqrt(max(match.cov[6, 6], 0.0))),
                          estimated=True, tau_start_s=float("nan"))
    first = flights[0][0]
    return Identification(delay=delay, loes=loes, metrics=metrics, freq_hz=frs[0].freq_hz,
                          duration_s=spec.duration_s, dt_s=first.dt_s, options=options,
                          method="frequency_response", stick_delay=None,
                          match_cost=match.cost)
