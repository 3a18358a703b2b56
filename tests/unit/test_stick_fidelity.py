"""The streamed stick's fidelity to the plan (groundtune.core.stick_fidelity)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.excitation import ExcitationSpec, generate, sample
from groundtune.core.stick_fidelity import FIDELITY_WARN, MAX_HOLD_S, stick_fidelity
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
    assert fid.longest_off_s < 0.05


def test_a_coarse_staircase_is_not_faithful_and_its_holds_are_found() -> None:
    fid = stick_fidelity(T, _reported(0.04, hold_s=0.3), SIGNAL, START)
    assert fid.relative_rms > FIDELITY_WARN
    assert not fid.faithful
    assert fid.longest_off_s == pytest.approx(0.3, abs=0.03)


def test_a_fine_staircase_stays_faithful() -> None:
    assert stick_fidelity(T, _reported(0.0, hold_s=0.02), SIGNAL, START).faithful


def test_the_trim_is_the_value_before_the_start() -> None:
    shifted = stick_fidelity(T, _reported(0.0) + 0.05, SIGNAL, START)
    assert shifted.relative_rms < 0.02


def test_too_few_samples_inside_the_played_span_are_refused() -> None:
    with pytest.raises(DataError):
        stick_fidelity(T[:70], _reported(0.0)[:70], SIGNAL, START)


def _with_hold(t0_s: float, hold_s: float) -> np.ndarray:
    """The exact plan with one stall: the value at ``t0_s`` held for ``hold_s``."""
    eta = _reported(0.0)
    k = (T >= t0_s) & (T < t0_s + hold_s)
    eta[k] = eta[np.argmax(T >= t0_s)]
    return eta


def _moving(t0_s: float, span_s: float) -> bool:
    """The plan stays more than half its rms away from its value at ``t0`` through the whole
    of ``[t0 + span / 3, t0 + span]``."""
    rms = float(np.sqrt(np.mean(SIGNAL.u_rad**2)))
    start = float(sample(SIGNAL, t0_s - START))
    later = sample(SIGNAL, np.linspace(t0_s + span_s / 3, t0_s + span_s, 20) - START)
    return bool(np.all(np.abs(later - start) > 0.5 * rms))


@pytest.mark.parametrize("t0_s", [t for t in np.arange(1.6, 11.0, 0.37) if _moving(t, 0.6)])
def test_a_stall_where_the_plan_moves_is_found_and_not_faithful(t0_s: float) -> None:
    fid = stick_fidelity(T, _with_hold(t0_s, 0.6), SIGNAL, START)
    assert MAX_HOLD_S < fid.longest_off_s <= 0.6  # off the plan once the plan moved away
    assert not fid.faithful and "off the plan for" in fid.reason()


def test_the_stall_positions_are_many() -> None:
    assert sum(_moving(t, 0.6) for t in np.arange(1.6, 11.0, 0.37)) >= 5


def test_at_a_slow_peak_a_quantised_value_held_is_on_the_plan() -> None:
    """1-us steps of a 1-deg stick (the RC_CHANNELS resolution) hold a value for a while where
    the plan turns: no stall."""
    step = np.radians(25.0) / 500.0
    fid = stick_fidelity(T, TRIM + np.round((_reported(0.0) - TRIM) / step) * step, SIGNAL, START)
    assert fid.longest_off_s == 0.0 and fid.faithful


def test_a_short_hold_and_the_rest_at_trim_are_faithful() -> None:
    fid = stick_fidelity(T, _with_hold(6.0, MAX_HOLD_S - 0.06), SIGNAL, START)
    assert fid.faithful and fid.reason() == ""  # the 1.5-s lead and tail at trim do not count
