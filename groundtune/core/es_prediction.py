"""The structural prediction of the metrics as they are measured: an equivalent-system match.

:func:`groundtune.core.delayed_placement.delayed_metrics` predicts (zeta, omega_n) at new gains
from the two slowest poles of the delayed loop (the identified closed loop backed out to the
open loop, re-closed through the delay and the actuator lag). Every metric the product reports
is instead the equivalent-system (ES) match of a 2-state LOES plus a delay to the closed loop's
frequency responses over the band. Here the same delayed loop's responses

    x / eta (j w) = D(j w) (j w I - A_ol - D(j w) b F(k))^-1 b,
    D(s) = exp(-tau_t s) / (tau_a s + 1),  tau_t = max(0, tau - tau_a)

(the stick passes the delay and the lag with the feedback; the delay exact, no Pade) on the
band's log grid are matched by the LOES ``[L_alpha, L_q, L_eta, M_alpha, M_q, M_eta]`` and a
delay with the MIL-STD-1797A cost per point, summed over the channels,

    (20 log10 |G / G_hat|)^2 + PHASE_WEIGHT (angle(G / G_hat) [deg])^2,

and (zeta, omega_n) come from det/trace of the matched A. The channels are the identifier's:
``q`` and ``az`` (a_z / eta = (V0 / g)(s alpha / eta - q / eta); the scale cancels in the
cost, so no airspeed is needed), ``alpha`` when present. The match starts from the delay-free
loop at the new gains with the identified delay, so it is a deterministic, smooth function of
the gains (the Gauss-Newton placement differentiates it by finite differences).

``loop="reclosed"`` matches another loop instead: the identified closed-loop response itself,
``G = C (sI - A(k0))^-1 b exp(-tau s)`` (the LOES with its delay, no back-out to an open loop),
with only the feedback's change ``dF = F(k) - F(k0)`` closed around it,

    G_k = G / (1 - dF G),

which is exact for the true responses (the stick and the feedback enter the loop at the same
point; on the SITL's linearized loop the re-closed true response is the true response at the
new gains to 1e-15): its only error is the LOES's mismatch to the loop it was fitted to.

Measured (``bench/structural_width.py --prediction poles es reclose``, ``paper_fr_pair``
seeds 1-100, maneuver 2 -> 3 against the truth's change): the ES match of the delayed loop
gives the slow poles' prediction to < 1 point (zeta -15 % median on the truth's LOES, as the
poles); the re-closed LOES +3 % zeta but +17 % omega_n. Neither is wired into the strategy;
re-closing the MEASURED response is (:mod:`groundtune.core.measured_reclose`, ``[strategy]
structural_prediction = "measured"``).

Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from groundtune.core.es_problem import DB_PER_NEPER, DEG_PER_RAD, PHASE_WEIGHT
from groundtune.core.loes import loes_polynomials
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.placement import FeedbackTerm, LinearModel, feedback_row
from groundtune.errors import DataError, IdentificationError

__all__ = ["ES_CHANNELS", "DEFAULT_POINTS", "DEFAULT_BAND_HZ", "LOOPS", "delayed_loop_responses",
           "reclosed_responses", "es_loes_fit", "es_metrics"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Channels the match may use (alpha, q [rad/s], a_z up to its scale V0 / g).
ES_CHANNELS: tuple[str, ...] = ("alpha", "q", "az")
#: Log-spaced points over the band.
DEFAULT_POINTS = 16
#: The scenarios' identification band [Hz].
DEFAULT_BAND_HZ = (0.2, 2.0)
#: The loops :func:`es_metrics` can match (module doc).
LOOPS: tuple[str, ...] = ("delayed", "reclosed")

def _check_channels(channels: Sequence[str]) -> None:
    bad = [c for c in channels if c not in ES_CHANNELS]
    if bad or "q" not in channels or len(set(channels)) != len(channels):
        raise DataError(f"ES prediction channels {tuple(channels)!r}: q and any of "
                                  f"{', '.join(ES_CHANNELS)}, each once")


def _grid(band_hz: tuple[float, float], points: int) -> FloatArray:
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0.0 < lo < hi and math.isfinite(hi)) or points < 4:
        raise DataError(f"ES prediction needs a band 0 < f_min < f_max and >= 4 points, got "
                        f"{band_hz!r}, {points!r}")
    return np.asarray(2.0 * math.pi * np.geomspace(lo, hi, points), dtype=np.float64)


def _channel_table(x: ComplexArray, s: ComplexArray, channels: Sequence[str]) -> ComplexArray:
    """(M, C) channel responses from the (M, 2) state responses [alpha, q]."""
    table = {"alpha": x[:, 0], "q": x[:, 1], "az": s * x[:, 0] - x[:, 1]}
    return np.asarray(np.column_stack([table[c] for c in channels]), dtype=np.complex128)


def delayed_loop_responses(model: LinearModel, terms: Sequence[FeedbackTerm],
                           gains_flown: Sequence[float] | FloatArray,
                           gains: Sequence[float] | FloatArray, delay_s: float,
                           omega_rad_s: FloatArray, actuator_tau_s: float = 0.0) -> ComplexArray:
    """(M, 2) responses [alpha / eta, q / eta] of the delayed loop at ``gains`` (module doc)."""
    if not (math.isfinite(delay_s) and delay_s >= 0.0 and actuator_tau_s >= 0.0):
        raise DataError(f"delay {delay_s!r} s and actuator lag {actuator_tau_s!r} s must be >= 0")
    a_cl = np.asarray(model.a_matrix, dtype=np.float64)
    b = np.asarray(model.b_matrix, dtype=np.float64).reshape(-1)
    if a_cl.shape != (2, 2):
        raise IdentificationError(f"the ES prediction needs a 2x2 model, got {a_cl.shape}")
    a_ol = a_cl - np.outer(b, feedback_row(terms, gains_flown, 2))
    bf = np.outer(b, feedback_row(terms, gains, 2))
    tau_t = max(0.0, delay_s - actuator_tau_s)
    s = 1j * np.asarray(omega_rad_s, dtype=np.float64)
    d = np.exp(-tau_t * s) / (actuator_tau_s * s + 1.0)
    mats = s[:, None, None] * np.eye(2) - a_ol - d[:, None, None] * bf
    x = np.linalg.solve(mats, np.broadcast_to(b, (s.size, 2))[..., None])[..., 0]
    return np.asarray(d[:, None] * x, dtype=np.complex128)


def reclosed_responses(model: LinearModel, terms: Sequence[FeedbackTerm],
                       gains_flown: Sequence[float] | FloatArray,
                       gains: Sequence[float] | FloatArray, delay_s: float,
                       omega_rad_s: FloatArray) -> ComplexArray:
    """(M, 2) [alpha / eta, q / eta] of the identified response re-closed at ``gains``:
    ``G / (1 - dF G)`` (module doc)."""
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise DataError(f"delay {delay_s!r} s must be >= 0")
    a = np.asarray(model.a_matrix, dtype=np.float64)
    b = np.asarray(model.b_matrix, dtype=np.float64).reshape(-1)
    if a.shape != (2, 2):
        raise IdentificationError(f"the ES prediction needs a 2x2 model, got {a.shape}")
    s: ComplexArray = (1j * np.asarray(omega_rad_s, dtype=np.float64)).astype(np.complex128)
    p = np.array([a[0, 0], a[0, 1], b[0], a[1, 0], a[1, 1], b[1], delay_s])
    g = _loes(p, s)
    df = feedback_row(terms, gains, 2) - feedback_row(terms, gains_flown, 2)
    return np.asarray(g / (1.0 - g @ df)[:, None], dtype=np.complex128)


def _loes(p: FloatArray, s: ComplexArray) -> ComplexArray:
    """(M, 2) LOES [alpha / eta, q / eta] of p = [theta, tau]."""
    n_alpha, n_q, den = loes_polynomials(p[:6], s)
    delay = np.exp(-s * float(p[6])) / den
    return np.column_stack((n_alpha * delay, n_q * delay)).astype(np.complex128)


def es_loes_fit(omega_rad_s: FloatArray, responses: ComplexArray, start: FloatArray,
                channels: Sequence[str] = ("q", "az"), weights: FloatArray | None = None
                ) -> tuple[FloatArray, float]:
    """Match the LOES and a delay to (M, 2) state responses [alpha, q] through ``channels``.

    ``start``: [theta (6), tau]; ``weights``: (M,) cost weight per point (None: 1, the points
    of a log grid). Returns (p = [theta, tau], cost per unit weight).

    Levenberg-Marquardt from the warm start, ``tau`` free. The identifier's solver
    (:mod:`.es_match`: bounded trust region, ``tau`` in its window around the start, 3-point
    Jacobian) on the same cost was measured in its place (2026-12-22): on 30 sessions of
    ``paper_fr_pair`` (measured prediction) every session's final gains moved, by up to 7e-8
    relative (no stop, maneuver count or flight time changed), and a match took 23-24 ms of
    CPU against 13-17 ms; so the two fits stay apart and share the LOES evaluation
    (:func:`groundtune.core.loes.loes_polynomials`) and the cost's constants
    (:mod:`.es_problem`).

    Raises
    ------
    DataError
        Unknown channels or no q.
    IdentificationError
        The match is not finite.
    """
    _check_channels(channels)
    s: ComplexArray = (1j * np.asarray(omega_rad_s, dtype=np.float64)).astype(np.complex128)
    measured = _channel_table(np.asarray(responses, dtype=np.complex128), s, channels)
    phase_w = math.sqrt(PHASE_WEIGHT)
    w = np.ones(s.size) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (s.size,) or not np.all(w >= 0.0) or not float(np.sum(w)) > 0.0:
        raise DataError(f"ES weights must be {s.size} values >= 0, not all 0")
    root = np.sqrt(w)[:, None]

    def residuals(p: FloatArray) -> FloatArray:
        ratio = measured / _channel_table(_loes(p, s), s, channels)
        out = np.concatenate([(DB_PER_NEPER * root * np.log(np.abs(ratio))).ravel(),
                              (phase_w * root * (DEG_PER_RAD * np.angle(ratio))).ravel()])
        return np.where(np.isfinite(out), out, 1e6)

    sol = optimize.least_squares(residuals, np.asarray(start, dtype=np.float64), method="lm",
                                 x_scale="jac", xtol=1e-13, ftol=1e-13, gtol=1e-13,
                                 max_nfev=2000)
    p = np.asarray(sol.x, dtype=np.float64)
    if not np.all(np.isfinite(p)):
        raise IdentificationError("the ES prediction's match is not finite")
    return p, float(np.sum(sol.fun ** 2) / np.sum(w))


def es_metrics(model: LinearModel, terms: Sequence[FeedbackTerm],
               gains_flown: Sequence[float] | FloatArray, gains: Sequence[float] | FloatArray,
               delay_s: float, actuator_tau_s: float = 0.0,
               band_hz: tuple[float, float] = DEFAULT_BAND_HZ, points: int = DEFAULT_POINTS,
               channels: Sequence[str] = ("q", "az"), loop: str = "delayed") -> FloatArray:
    """``[zeta, omega_n]`` of the ES match of the delayed loop at ``gains`` (not anchored, as
    :func:`groundtune.core.delayed_placement.delayed_metrics`); ``loop="reclosed"``: of the
    identified response re-closed there instead (module doc; ``actuator_tau_s`` unused).

    Raises
    ------
    DataError
        Bad band, points, channels, delay or loop.
    IdentificationError
        If the matched A has ``det <= 0`` (no short period) or the match fails.
    """
    omega = _grid(band_hz, points)
    if loop == "delayed":
        x = delayed_loop_responses(model, terms, gains_flown, gains, delay_s, omega,
                                   actuator_tau_s)
    elif loop == "reclosed":
        x = reclosed_responses(model, terms, gains_flown, gains, delay_s, omega)
    else:
        raise DataError(f"ES prediction loop {loop!r}; valid: {', '.join(LOOPS)}")
    a_cl = np.asarray(model.a_matrix, dtype=np.float64)
    b = np.asarray(model.b_matrix, dtype=np.float64).reshape(-1)
    a_k = a_cl + np.outer(b, feedback_row(terms, gains, 2) - feedback_row(terms, gains_flown, 2))
    start = np.array([a_k[0, 0], a_k[0, 1], b[0], a_k[1, 0], a_k[1, 1], b[1], delay_s])
    p, _ = es_loes_fit(omega, x, start, channels)
    return zeta_omega_n(p[:6])

