"""Pole placement with the delay in the feedback path (groundtune.core.delayed_placement).

The reference is a delayed loop built here: the paper's open-loop short period (A_OL, B) with
the feedback through a pure delay, its truth at any gains the two slowest poles of that loop
(the same Pade loop as core.margins, so the reference is exact for the method's loop model).
The "identified" model at other gains is a 2-state model with the true slow poles there
(trace and determinant matched, b kept).
"""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.delayed_placement import delayed_coefficients, place_gains_delayed
from groundtune.core.placement import FeedbackTerm, LinearModel, place_gains
from groundtune.errors import IdentificationError

FEEDBACK = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
A_OL = np.array([[-2.0, 1.0], [-33.93, -9.68]])
B = np.array([-0.2, -60.0])
AIRFRAME = LinearModel(A_OL, B)
TAU_S = 0.05


def _true_metrics(gains: np.ndarray | tuple[float, ...]) -> np.ndarray:
    c = delayed_coefficients(AIRFRAME, FEEDBACK, (0.0, 0.0), gains, TAU_S)
    wn = np.sqrt(c[1])
    return np.array([c[0] / (2.0 * wn), wn])


def _identified_at(gains: tuple[float, float]) -> LinearModel:
    """The 2-state model with the true slow poles at ``gains`` and the airframe's b."""
    zeta, wn = _true_metrics(gains)
    a_cl = A_OL + np.outer(B, -np.asarray(gains))
    # keep the first row (the b-independent structure) and solve the second for tr, det
    tr, det = -2.0 * zeta * wn, wn**2
    a11, a12 = a_cl[0]
    a22 = tr - a11
    a21 = (a11 * a22 - det) / a12
    return LinearModel(np.array([[a11, a12], [a21, a22]]), B)


def test_without_delay_it_is_the_delay_free_placement() -> None:
    model = _identified_at((-0.05, 0.02))
    free = place_gains(model, FEEDBACK, (-0.05, 0.02), 0.7, 5.0)
    delayed = place_gains_delayed(model, FEEDBACK, (-0.05, 0.02), 0.7, 5.0, delay_s=0.0)
    np.testing.assert_allclose(delayed, free, rtol=1e-7, atol=1e-9)


def test_from_the_airframe_itself_it_places_the_delayed_loop_exactly() -> None:
    """At the open loop the identified model is the airframe: the delayed loop at the placed
    gains has the targets (the delay-free placement misses them by more than 5 %)."""
    target = np.array([0.7, 5.0])
    free = place_gains(AIRFRAME, FEEDBACK, (0.0, 0.0), 0.7, 5.0)
    delayed = place_gains_delayed(AIRFRAME, FEEDBACK, (0.0, 0.0), 0.7, 5.0, delay_s=TAU_S)
    np.testing.assert_allclose(_true_metrics(delayed), target, rtol=1e-6)
    assert np.max(np.abs(_true_metrics(free) / target - 1.0)) > 0.05


@pytest.mark.parametrize("flown", [(-0.05, 0.05), (0.1, 0.08)])
def test_the_prediction_is_anchored_at_the_identified_model(flown: tuple[float, float]) -> None:
    """Asked for the metrics the model already has at the flown gains, it returns them."""
    model = _identified_at(flown)
    a = model.a_matrix
    wn = float(np.sqrt(np.linalg.det(a)))
    zeta = -float(np.trace(a)) / (2.0 * wn)
    k = place_gains_delayed(model, FEEDBACK, flown, zeta, wn, delay_s=TAU_S)
    np.testing.assert_allclose(k, flown, atol=1e-7)


def test_a_model_the_gains_cannot_move_is_refused() -> None:
    still = LinearModel(A_OL, np.zeros(2))
    with pytest.raises(IdentificationError):
        place_gains_delayed(still, FEEDBACK, (0.0, 0.0), 0.7, 5.0, delay_s=TAU_S)
