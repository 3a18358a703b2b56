"""The delayed pole placement anchored at given metrics instead of the model's own (the
structural mode places from the estimate pooled at the flown gains, issue 14)."""

from __future__ import annotations

import numpy as np
from test_delayed_placement import FEEDBACK, TAU_S, _identified_at, _true_metrics

from groundtune.core.delayed_placement import delayed_metrics, place_gains_delayed

FLOWN = (-0.06, 0.05)
GOAL = (0.7, 5.0)


def _own_metrics(gains: tuple[float, float]) -> tuple[float, float]:
    a = _identified_at(gains).a_matrix
    wn = float(np.sqrt(np.linalg.det(a)))
    return -float(np.trace(a)) / (2.0 * wn), wn


def test_the_model_s_own_metrics_as_anchor_change_nothing() -> None:
    model = _identified_at(FLOWN)
    plain = place_gains_delayed(model, FEEDBACK, FLOWN, *GOAL, TAU_S)
    anchored = place_gains_delayed(model, FEEDBACK, FLOWN, *GOAL, TAU_S,
                                   anchor=_own_metrics(FLOWN))
    np.testing.assert_allclose(anchored, plain, atol=1e-9)


def test_an_anchor_moves_the_placement_by_the_structure() -> None:
    """Anchored at metrics 2 % above the model's, the placed gains' predicted metrics (on the
    model, from its own metrics) land 2 % below the goal: the anchor shifts the whole map."""
    model = _identified_at(FLOWN)
    own = np.array(_own_metrics(FLOWN))
    high = tuple(float(x) for x in own * 1.02)
    k = place_gains_delayed(model, FEEDBACK, FLOWN, *GOAL, TAU_S, anchor=high)
    shift = (delayed_metrics(model, FEEDBACK, FLOWN, k, TAU_S)
             - delayed_metrics(model, FEEDBACK, FLOWN, FLOWN, TAU_S))
    np.testing.assert_allclose(own + shift, np.asarray(GOAL) - 0.02 * own, rtol=1e-6)
    assert not np.allclose(k, place_gains_delayed(model, FEEDBACK, FLOWN, *GOAL, TAU_S))
    assert np.all(np.isfinite(_true_metrics(tuple(k))))
