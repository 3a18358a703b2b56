"""The streamed stick's fidelity to the plan (groundtune.core.stick_fidelity)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.excitation import ExcitationSpec, generate, sample
from groundtune.core.stick_fidelity import FIDELITY_WARN, stick_fidelity
from groundtune.errors import DataError

SPEC = ExcitationSpec("multisine", np.radians(1.0), 10.0, 0.2, 2.0)
SIGNAL = generate(SPEC, 0.002)
T = np.arange(0.0, 13.0, 0.02)  # 1.5 s before, 10 s played, 1.5 s after
START = 1.5
TRIM = 0.01


def _reported(lag_s: float, hold_s: float | None = None) -> np.ndarray:
    """The stick the vehicle reports: the plan ``lag_s`` late, held ``hold_s`` at a time."""
    rel = T - START - lag_s
    if hold_s is not None:
        rel = np.floor(rel / hold_s) * hold_s
    u = np.where((rel >= 0) & (rel <= SPEC.duration_s), sample(SIGNAL, np.clip(rel, 0, 10)), 0.0)
    return TRIM + u


@given(st.sampled_from([0.0, 0.02, 0.06, 0.1, 0.24]))
@settings(max_examples=5, deadline=None)
def test_the_plan_flown_late_is_faithful_at_its_lag(lag_s: float) -> None:
    fid = stick_fidelity(T, _reported(lag_s), SIGNAL, START)
    assert fid.lag_s == pytest.approx(lag_s, abs=0.006)
    assert fid.relative_rms < 0.02
    assert fid.faithful
    assert fid.longest_hold_s < 0.05


def test_a_coarse_staircase_is_not_faithful_and_its_holds_are_found() -> None:
    fid = stick_fidelity(T, _reported(0.04, hold_s=0.3), SIGNAL, START)
    assert fid.relative_rms > FIDELITY_WARN
    assert not fid.faithful
    assert fid.longest_hold_s == pytest.approx(0.3, abs=0.03)


def test_a_fine_staircase_stays_faithful() -> None:
    assert stick_fidelity(T, _reported(0.0, hold_s=0.02), SIGNAL, START).faithful


def test_the_trim_is_the_value_before_the_start() -> None:
    shifted = stick_fidelity(T, _reported(0.0) + 0.05, SIGNAL, START)
    assert shifted.relative_rms < 0.02


def test_too_few_samples_inside_the_played_span_are_refused() -> None:
    with pytest.raises(DataError):
        stick_fidelity(T[:70], _reported(0.0)[:70], SIGNAL, START)
