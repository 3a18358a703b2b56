"""The delayed loop's metrics by an equivalent-system match (groundtune.core.es_prediction)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundtune.core.es_prediction import (
    delayed_loop_responses,
    es_loes_fit,
    es_metrics,
    reclosed_responses,
)
from groundtune.core.placement import FeedbackTerm, LinearModel, predict_loop
from groundtune.errors import DataError

TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
K0 = (-0.12, 0.06)
MODEL = LinearModel(np.array([[-8.0, 1.1], [-24.0, -0.9]]), np.array([0.2, -67.0]))
OMEGA = 2.0 * math.pi * np.geomspace(0.2, 2.0, 16)


def _scalar_loop(gains: tuple[float, float], delay_s: float, lag_s: float) -> np.ndarray:
    """[alpha, q] / eta of the loop written as a scalar feedback: X = P D (eta + F X), with
    P = (sI - A_ol)^-1 b, D = exp(-(tau - lag) s) / (lag s + 1) and F = -k."""
    a_ol = MODEL.a_matrix + np.outer(MODEL.b_matrix, K0)  # F(k0) = -k0
    f = -np.asarray(gains)
    out = []
    for w in OMEGA:
        s = 1j * w
        p = np.linalg.solve(s * np.eye(2) - a_ol, MODEL.b_matrix)
        d = np.exp(-(delay_s - lag_s) * s) / (lag_s * s + 1.0)
        out.append(p * d / (1.0 - d * (f @ p)))
    return np.array(out)


@pytest.mark.parametrize("gains", [K0, (-0.05, 0.03), (-0.2, 0.1)])
def test_loop_responses_are_the_scalar_feedback_loop(gains: tuple[float, float]) -> None:
    got = delayed_loop_responses(MODEL, TERMS, K0, gains, 0.08, OMEGA, actuator_tau_s=0.02)
    np.testing.assert_allclose(got, _scalar_loop(gains, 0.08, 0.02), rtol=1e-10)


@pytest.mark.parametrize("gains", [K0, (-0.05, 0.03), (-0.2, 0.1)])
def test_without_delay_the_match_is_the_two_state_loop(gains: tuple[float, float]) -> None:
    # No delay, no lag: the re-closed loop is itself a LOES, so its match is exact.
    got = es_metrics(MODEL, TERMS, K0, gains, 0.0)
    np.testing.assert_allclose(got, predict_loop(MODEL, TERMS, K0, gains).metrics, rtol=1e-8)


def test_the_match_recovers_a_delayed_loes_from_another_start() -> None:
    theta = np.array([-1.9, 0.97, -0.15, -30.0, -4.2, -55.0])
    tau = 0.07
    s = 1j * OMEGA
    den = s * s - (theta[0] + theta[4]) * s + (theta[0] * theta[4] - theta[1] * theta[3])
    alpha = (theta[2] * s + theta[1] * theta[5] - theta[4] * theta[2]) / den
    q = (theta[5] * s + theta[3] * theta[2] - theta[0] * theta[5]) / den
    x = np.column_stack((alpha, q)) * np.exp(-tau * s)[:, None]
    start = np.concatenate((theta * 1.15, [0.03]))
    for channels in (("q", "az"), ("q", "alpha"), ("alpha", "q", "az")):
        p, cost = es_loes_fit(OMEGA, x, start, channels)
        np.testing.assert_allclose(p, np.concatenate((theta, [tau])), rtol=1e-6)
        assert cost < 1e-12


def test_zero_weights_leave_corrupted_points_out_of_the_match() -> None:
    theta = np.array([-1.9, 0.97, -0.15, -30.0, -4.2, -55.0])
    tau = 0.07
    s = 1j * OMEGA
    den = s * s - (theta[0] + theta[4]) * s + (theta[0] * theta[4] - theta[1] * theta[3])
    x = np.column_stack(((theta[2] * s + theta[1] * theta[5] - theta[4] * theta[2]) / den,
                         (theta[5] * s + theta[3] * theta[2] - theta[0] * theta[5]) / den))
    x = x * np.exp(-tau * s)[:, None]
    x[:3] *= 1.3 * np.exp(0.4j)  # three corrupted points
    w = np.ones(OMEGA.size)
    w[:3] = 0.0
    start = np.concatenate((theta * 1.1, [0.05]))
    p, cost = es_loes_fit(OMEGA, x, start, weights=w)
    np.testing.assert_allclose(p, np.concatenate((theta, [tau])), rtol=1e-6)
    assert cost < 1e-12
    p_all, cost_all = es_loes_fit(OMEGA, x, start)
    assert cost_all > 1e-3 and not np.allclose(p_all, p, rtol=1e-3)
    with pytest.raises(DataError, match="weights"):
        es_loes_fit(OMEGA, x, start, weights=np.zeros(OMEGA.size))


def test_with_delay_the_metrics_are_the_match_of_the_scalar_loop() -> None:
    gains = (-0.05, 0.03)
    got = es_metrics(MODEL, TERMS, K0, gains, 0.08, actuator_tau_s=0.02)
    a_k = MODEL.a_matrix + np.outer(MODEL.b_matrix, np.subtract(K0, gains))
    start = np.array([a_k[0, 0], a_k[0, 1], MODEL.b_matrix[0], a_k[1, 0], a_k[1, 1],
                      MODEL.b_matrix[1], 0.08])
    p, _ = es_loes_fit(OMEGA, _scalar_loop(gains, 0.08, 0.02), start)
    wn = math.sqrt(p[0] * p[4] - p[1] * p[3])
    np.testing.assert_allclose(got, [-(p[0] + p[4]) / (2.0 * wn), wn], rtol=1e-8)
    # the delay and the lag move the match away from the delay-free loop
    assert not np.allclose(got, es_metrics(MODEL, TERMS, K0, gains, 0.0), rtol=1e-3)


def _two_step_reclosure(gains: tuple[float, float], delay_s: float) -> np.ndarray:
    """The identified response G backed out to Q = G / (1 + F(k0) G) (its open loop, delay
    included), then closed at F(k): Q / (1 - F(k) Q)."""
    out = []
    for w in OMEGA:
        s = 1j * w
        g = np.linalg.solve(s * np.eye(2) - MODEL.a_matrix, MODEL.b_matrix) * np.exp(-delay_s * s)
        q = g / (1.0 + (-np.asarray(K0)) @ g)
        out.append(q / (1.0 - (-np.asarray(gains)) @ q))
    return np.array(out)


@pytest.mark.parametrize("gains", [K0, (-0.05, 0.03), (-0.2, 0.1)])
def test_reclosed_responses_are_the_back_out_and_re_closure(gains: tuple[float, float]) -> None:
    got = reclosed_responses(MODEL, TERMS, K0, gains, 0.08, OMEGA)
    np.testing.assert_allclose(got, _two_step_reclosure(gains, 0.08), rtol=1e-10)


def test_reclosed_at_the_flown_gains_is_the_identified_model() -> None:
    own = es_metrics(MODEL, TERMS, K0, K0, 0.08, loop="reclosed")
    np.testing.assert_allclose(own, predict_loop(MODEL, TERMS, K0, K0).metrics, rtol=1e-8)
    # elsewhere the delay is in the change: not the delay-free loop's metrics
    moved = es_metrics(MODEL, TERMS, K0, (-0.05, 0.03), 0.08, loop="reclosed")
    assert not np.allclose(moved, predict_loop(MODEL, TERMS, K0, (-0.05, 0.03)).metrics,
                           rtol=1e-3)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"loop": "open"}, "loop"),
    ({"channels": ("az",)}, "channels"),
    ({"channels": ("q", "theta")}, "channels"),
    ({"channels": ("q", "q")}, "channels"),
    ({"band_hz": (2.0, 0.2)}, "band"),
    ({"points": 3}, "band"),
])
def test_bad_settings_are_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(DataError, match=match):
        es_metrics(MODEL, TERMS, K0, K0, 0.05, **kwargs)  # type: ignore[arg-type]


def test_a_negative_delay_is_refused() -> None:
    with pytest.raises(DataError, match="delay"):
        delayed_loop_responses(MODEL, TERMS, K0, K0, -0.01, OMEGA)
