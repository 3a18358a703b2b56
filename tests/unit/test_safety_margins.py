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


# --- the actuator lag (the vehicle profile's, or the scenario's [safety] actuator_tau_s) -------

def _lagged(lag_s: float) -> SafetyLimits:
    return SafetyLimits(WIDE.gain_names, WIDE.lower, WIDE.upper, WIDE.max_step,
                        actuator_tau_s=lag_s)


def test_an_update_stable_in_the_2_state_model_short_of_margin_with_the_lag_is_refused() -> None:
    """A strong pitch-rate feedback (k_q = -1.0) with no identified delay left beyond the lag
    (a short, noisy delay estimate): well damped in the 2-state model and with the lag
    omitted, but a 40-ms servo lag leaves 39 deg of phase margin: refused, naming it."""
    gains = (0.0, -1.0)
    assert np.all(predict_loop(MODEL, TERMS, (0.0, 0.0), gains).poles.real < -5.0)
    assert _check(gains, delay_s=0.0)[0]  # the lag omitted (the former default): passes
    ok, reasons = _check(gains, delay_s=0.0, limits=_lagged(0.040))
    assert not ok and len(reasons) == 1, reasons
    assert reasons[0].startswith("phase margin 39.") and "40 ms actuator lag" in reasons[0]
    assert "below the minimum 45 deg" in reasons[0]


def test_the_lag_is_checked_without_an_identified_delay() -> None:
    gains = (0.0, -1.0)
    assert _check(gains, delay_s=None)[0]
    ok, reasons = _check(gains, delay_s=None, limits=_lagged(0.040))
    assert not ok and "phase margin" in reasons[0] and "0 ms delay" in reasons[0], reasons


def test_an_update_unstable_with_the_delay_and_the_sitl_lag_is_refused_as_unstable() -> None:
    """The SITL's loop: 49 ms identified, of which the elevator's 20-ms lag (profile sitl):
    k_q = -0.8 is well damped in the 2-state model, unstable in the loop with both."""
    gains = (0.0, -0.8)
    assert np.all(predict_loop(MODEL, TERMS, (0.0, 0.0), gains).poles.real < -5.0)
    m = loop_margins(MODEL, TERMS, (0.0, 0.0), gains, delay_s=TAU_S, actuator_tau_s=0.020)
    assert np.max(m.poles.real) > 0.0
    ok, reasons = _check(gains, limits=_lagged(0.020))
    assert not ok and len(reasons) == 1, reasons
    assert "unstable with the 29 ms delay and the 20 ms actuator lag" in reasons[0]


def test_the_lag_is_the_part_of_the_identified_delay_it_covers() -> None:
    """49 ms identified, 20 ms of it the SITL's lag: a 29-ms pure delay and the lag."""
    m = loop_margins(MODEL, TERMS, (0.0, 0.0), (0.0, -0.3), delay_s=TAU_S, actuator_tau_s=0.020)
    assert m.delay_s == pytest.approx(0.029) and m.actuator_tau_s == pytest.approx(0.020)
    ok, reasons = _check((0.0, -0.3), limits=_lagged(0.020))
    assert ok, reasons  # 6.8 dB / 48 deg: a lag costs less phase than a pure delay as long
    assert not _check((0.0, -0.3))[0]  # ... and with all 49 ms a pure delay, refused
