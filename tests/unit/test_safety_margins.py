"""The safety gate with the delay and the actuator lag in the loop (issue 15, item 6).

The model is the paper case's open-loop short period as the quick start identified it (A and b of
the LOES with the SAS removed), with the paper's 49-ms equivalent delay. A strong pitch-rate
feedback is stable in the 2-state prediction (it only adds damping there) but unstable once the
delay is in the loop: the gate must refuse it and say so; a moderate one that is stable with the
delay but short of 6 dB / 45 deg must be refused naming the margin; the tuned gains pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.margins import loop_margins
from groundtune.core.placement import FeedbackTerm, LinearModel, predict_loop
from groundtune.core.safety import SafetyLimits, check_update

A_OL = np.array([[-8.058, 1.185], [-18.262, -3.631]])
B = np.array([0.914, -67.090])
MODEL = LinearModel(A_OL, B)  # identified at gains (0, 0): the open loop itself
TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
TAU_S = 0.049
WIDE = SafetyLimits(("SAS_KALPHA", "SAS_KQ"), lower=(-1.0, -1.0), upper=(1.0, 1.0),
                    max_step=(2.0, 2.0))


def _check(gains: tuple[float, float], delay_s: float | None = TAU_S,
           limits: SafetyLimits = WIDE) -> tuple[bool, tuple[str, ...]]:
    v = check_update(limits, (0.0, 0.0), gains, model=MODEL, model_gains=(0.0, 0.0),
                     feedback=TERMS, delay_s=delay_s)
    return v.ok, v.reasons


def test_an_update_stable_in_the_2_state_model_but_unstable_with_the_delay_is_refused() -> None:
    gains = (0.0, -0.6)
    two_state = predict_loop(MODEL, TERMS, (0.0, 0.0), gains)
    assert np.all(two_state.poles.real < -5.0)  # the old gate's view: well damped
    assert _check(gains, delay_s=None)[0]  # without the delay it passes
    ok, reasons = _check(gains)
    assert not ok and len(reasons) == 1
    assert "unstable with the 49 ms delay" in reasons[0] and "though stable without" in reasons[0]


def test_an_update_stable_with_the_delay_but_short_of_the_margins_is_refused_naming_them() -> None:
    ok, reasons = _check((0.0, -0.3))
    assert not ok
    assert any(r.startswith("gain margin 4.") and "below the minimum 6 dB" in r for r in reasons)
    assert any(r.startswith("phase margin 4") and "below the minimum 45 deg" in r
               for r in reasons), reasons


def test_the_minimum_margins_are_the_scenarios() -> None:
    lax = SafetyLimits(WIDE.gain_names, WIDE.lower, WIDE.upper, WIDE.max_step,
                       min_gain_margin_db=3.0, min_phase_margin_deg=30.0)
    assert _check((0.0, -0.3), limits=lax)[0]


def test_the_tuned_paper_gains_pass_with_wide_margins() -> None:
    ok, reasons = _check((-0.157, 0.0685))
    assert ok, reasons
    m = loop_margins(MODEL, TERMS, (0.0, 0.0), (-0.157, 0.0685), delay_s=TAU_S)
    assert m.gain_margin_db > 20.0


def test_margins_match_a_first_order_loop_worked_by_hand() -> None:
    """q' = -a q + b u with u = -k q through a pure delay: |L| = kb / |jw + a| crosses 1 at
    w_c = sqrt((kb)^2 - a^2), PM = 180 - 90 - atan(w_c / a)... in degrees, minus w_c tau."""
    a, b, k, tau = 2.0, 10.0, 3.0, 0.02
    model = LinearModel(np.array([[-a]]), np.array([b]))
    m = loop_margins(model, (FeedbackTerm(0, -1.0),), (0.0,), (k,), delay_s=tau)
    w_c = np.sqrt((k * b) ** 2 - a**2)
    pm = 180.0 - np.degrees(np.arctan2(w_c, a)) - np.degrees(w_c * tau)
    assert m.phase_crossover_rad_s == pytest.approx(w_c, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.2)
    # phase -180 where atan(w/a) + w tau = pi: solve, then GM = -20 log10(kb/|jw + a|)
    from scipy.optimize import brentq
    w_180 = brentq(lambda w: np.arctan2(w, a) + w * tau - np.pi, 1.0, 500.0)
    gm = -20.0 * np.log10(k * b / np.hypot(w_180, a))
    assert m.gain_margin_db == pytest.approx(gm, abs=0.05)
