"""Pooled frequency-response identification of sign-alternated records (issue #14).

An even-order (quadratic) output part, the same for equal and opposite sticks, biases the
match on one record; the pooled match of a +/- pair cancels it exactly."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from groundtune.core.es_match import MatchOptions, match_loes, match_loes_pooled
from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.freqresp import Samples, frequency_responses, pool_responses
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.identify_fr import identify_frequency_response_pooled
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError, IdentificationError
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

THETA = closed_loop_theta(-0.05, 0.06)
BAND = (0.2, 2.0)
LOES = MatchOptions(phugoid=False)  # the simulated 2-state LOES has no phugoid (es_transient)
EVEN_FRACTION = 0.1  # rms of the quadratic part / rms of q, as the SITL at 1° (bench)


def _record(sign: float, even: float = EVEN_FRACTION, duration_s: float = 10.0
            ) -> ShortPeriodRecord:
    sig = generate(ExcitationSpec("multisine", math.radians(1.0), duration_s, *BAND), 0.001)
    sig = replace(sig, u_rad=sign * sig.u_rad)
    rec = simulate_loes(THETA, TAU_TRUE_S, sig, dt_s=0.02, lead_s=1.0, tail_s=0.5)
    q = rec.q_rad_s - rec.q_rad_s[0]
    b, a = signal.bilinear([1.0], [0.3, 1.0], fs=50.0)  # q^2 through a 0.3-s lag
    quad = signal.lfilter(b, a, q * q)
    quad *= even * np.std(q) / np.std(quad)
    return replace(rec, q_rad_s=rec.q_rad_s + quad, az_g=rec.az_g - 3.0 * quad)


def _fr(rec: ShortPeriodRecord, grid: np.ndarray | None = None):  # type: ignore[no-untyped-def]
    t = rec.t_s
    return frequency_responses(Samples(t, rec.eta_rad), {"q": Samples(t, rec.q_rad_s),
                               "az": Samples(t, rec.az_g)}, BAND, rec.v0_m_s, grid_hz=grid)


def _error(theta: np.ndarray) -> float:
    return float(np.max(np.abs(zeta_omega_n(theta) / zeta_omega_n(THETA) - 1.0)))


def test_even_order_part_biases_one_record_and_cancels_in_the_pooled_pair() -> None:
    plus, minus = _fr(_record(1.0)), _fr(_record(-1.0))
    single = [_error(match_loes(fr, LOES).theta) for fr in (plus, minus)]
    pooled = _error(match_loes_pooled((plus, minus), LOES).theta)
    assert max(single) > 0.02, single  # the quadratic part matters on one record
    assert pooled < 5e-4, pooled


def test_pool_of_one_is_the_single_record_match() -> None:
    fr = _fr(_record(1.0))
    assert pool_responses((fr,)) is fr
    np.testing.assert_allclose(match_loes_pooled((fr,), LOES).theta, match_loes(fr, LOES).theta)


def test_pooled_identification_through_identify_options() -> None:
    options = IdentifyOptions(band_hz=BAND, method="frequency_response", phugoid=False)
    pair = (_record(1.0), _record(-1.0))
    pooled = identify_frequency_response_pooled(pair, options)
    single = identify(pair[1], options)
    truth = zeta_omega_n(THETA)
    assert np.max(np.abs(np.asarray(pooled.metrics.values) / truth - 1.0)) < 5e-4
    assert np.max(np.abs(np.asarray(single.metrics.values) / truth - 1.0)) > 0.02


def test_records_of_different_grids_are_refused() -> None:
    with pytest.raises(DataError, match="same channels and frequency grid"):
        pool_responses((_fr(_record(1.0)), _fr(_record(-1.0, duration_s=8.0))))
    with pytest.raises(DataError, match="no record"):
        identify_frequency_response_pooled((), IdentifyOptions(method="frequency_response"))


def test_pooling_takes_the_end_terms_only() -> None:
    frs = (_fr(_record(1.0)), _fr(_record(-1.0)))
    with pytest.raises(IdentificationError, match="pooled records"):
        match_loes_pooled(frs, MatchOptions(terms=("ends", "slow2")))
