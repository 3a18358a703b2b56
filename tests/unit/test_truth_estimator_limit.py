"""The estimator limit (groundtune's identifier on a noise-free maneuver): a diagnostic, not the
truth, and measurably different from it where the issue found the identifier biased."""

from __future__ import annotations

import math

import pytest

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import IdentifyOptions
from groundtune.evaluation.estimator_limit import _cached, estimator_limit
from sitl_bridge.config import SimConfig
from sitl_bridge.truth import truth

EXC = ExcitationSpec("multisine", math.radians(1.0), 10.0, 0.2, 2.0)
HELD = IdentifyOptions(band_hz=(0.2, 2.0), tau_s=0.0499)
FINAL = (-0.1564, 0.068)


def test_deterministic_cached_and_independent_of_noise_settings() -> None:
    a = estimator_limit(*FINAL, excitation=EXC, options=HELD, lead_s=1.5, tail_s=1.5)
    _cached.cache_clear()
    b = estimator_limit(*FINAL, excitation=EXC, options=HELD, lead_s=1.5, tail_s=1.5,
                        config=SimConfig(noise_scale=3.0, turbulence_w20_m_s=5.0))
    assert a.metrics == b.metrics and a.theta == b.theta and a.error is None
    assert estimator_limit(*FINAL, excitation=EXC, options=HELD, lead_s=1.5, tail_s=1.5) is b


def test_the_estimator_limit_is_not_the_truth_at_the_paper_final_gains() -> None:
    lim = estimator_limit(*FINAL, excitation=EXC, options=HELD, lead_s=1.5, tail_s=1.5)
    tru = truth(*FINAL, band_hz=(0.2, 2.0))
    assert lim.zeta == pytest.approx(0.703, abs=0.01)  # what the harness called the truth
    assert lim.omega_n == pytest.approx(4.98, abs=0.05)
    assert abs(lim.zeta / tru.zeta - 1.0) > 0.03  # the identifier's bias, beyond 2 %
