"""The structural prediction from the MEASURED closed-loop response, re-closed at other gains.

The structural mode (:mod:`groundtune.core.structural_mode`) predicts how (zeta, omega_n) move
between gain sets. ``[strategy] structural_prediction = "poles"`` takes the delayed loop's two
slowest poles on the latest maneuver's identified LOES
(:func:`groundtune.core.delayed_placement.delayed_metrics`); against the estimator-free truth
it under-predicts the zeta change from maneuver 2 to 3 by 15 % (median), even on the truth's
own LOES: the LOES is not the loop, and its slow poles are not its ES match.
``"measured"`` uses the identifier's own transient-corrected response at the flown gains
``k0`` instead, per unit stick, of the fed-back states ``G = [alpha / eta, q / eta]`` on the
band's excited frequencies (:class:`MeasuredResponse`; alpha from the kinematics
``s alpha = q + (g / V0) a_z`` when there is no vane). The stick and the feedback enter the loop
at the same point (``delta = D(s) (eta + F(k) x)``, the delay and actuator ``D`` shared), so
the loop at other gains is that response with only the feedback's change closed around it,

    G_k = G / (1 - dF G),   dF = F(k) - F(k0),

exact whatever the delay, actuator or higher-order dynamics (nothing of them is needed), and
the metrics there are the ES match of ``G_k`` as the identifier makes it (:func:`es_loes_fit`:
the LOES and a delay, the MIL-STD-1797A cost on ``q`` and ``a_z`` (and ``alpha`` with a vane),
each point weighted by its share of log-frequency). The prediction of a change is the
difference of two such matches, ``ES(G_k) - ES(G)``; it carries the sensor noise of ``G``
(bench/structural_measured.py: maneuver 2 -> 3 zeta -0 / 5 / 8 % median / rms / p90, omega_n
-1 / 8 / 13 %, against the poles' -14 / 18 / 26 % and -2 / 11 / 7 %).

Measured (2026-12-22, ``groundtune montecarlo scenarios/paper_fr_pair.toml --runs 100
--workers 1 --full --strategy strategy.structural_prediction=measured[+strategy.
structural_width=W]``, calm air; success / false convergence / median (p90) flight / sessions
stopping at maneuver 3):

=====================  ================================  ================================
prediction, width      seeds 1-100                       seeds 101-200
=====================  ================================  ================================
poles, 0.2             99 % / 1 % / 65 (91) s / 51        100 % / 0 % / 91 (91) s / 42
measured, 0.2          100 % / 0 % / 65 (91) s / 61       99 % / 1 % / 65 (91) s / 51
measured, 0.15         100 % / 0 % / 65 (91) s / 66       99 % / 1 % / 65 (91) s / 56
measured, 0.1          100 % / 0 % / 65 (91) s / 70       99 % / 1 % / 65 (91) s / 61
poles, 0.1             97 % / 3 % / 65 (94) s / 53        100 % / 0 % / 91 (91) s / 39
=====================  ================================  ================================

Seeds 201-300: poles 0.2 97 % / 3 % / 91 (91) s / 39; measured 0.2 98 % / 2 % / 65 (91) s /
51; measured 0.15 98 % / 2 % / 65 (91) s / 58 (the false convergences, seeds 209 and 250 in
both, 248 too with the poles, are the identifier's: omega_n read 1.2-2.3 % low). At width 0.2
the median of 65 s rests on 51 sessions of 100 stopping at maneuver 3 in two of the three seed
sets: it holds, but only just; 0.15 has 56-66.
Maneuver 3 lands the truth's zeta at -0.0 % median (poles: -0.7 %, -0.6 %), omega_n at
+0.5 % (poles +0.1 %, +0.2 %): the identifier's maneuver-2 omega_n reads ~0.4 % low and the
measured placement, anchored there, carries it (maneuver 2 re-flown from trim on 30 seeds,
anchored at its own estimate: estimate omega_n -0.5 %, the measured and the poles' placements
both land +0.5 %). The one false convergence of seeds 101-200 (seed 178, every
measured width) is the identifier's: maneuvers 2 and 3 both read omega_n 1.6-1.9 % low; the
poles' session (the same maneuver 2) stopped at maneuver 3 too, its truth omega_n +1.75 %,
inside by 0.25 %.
``bench/structural_measured.py``'s ``product`` way (this code path) on those campaigns'
maneuver 2 -> 3: zeta -2 / 7 / 10 % (median / rms / p90 |.|), omega_n -1 / 12 / 12 %
(seeds 101-200: -2 / 6 / 10 %, -0 / 15 / 10 %). Cost: ~10 ms per match, ~14 matches per
decision (the pool and the Gauss-Newton placement); a 3-maneuver session's wall time 1.58 ->
1.68 s (20 sessions, in-process SITL), a 20-session campaign 39 -> 37 s (fewer maneuvers).

Every match starts from the one before (warm start: the match at ``k0`` from the identified
LOES and delay, the re-closed ones from it), so the prediction is a deterministic function of
the response and the gains; the Gauss-Newton placement (:func:`place_gains_measured`)
differentiates it by forward differences.

Pure numerics: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.es_prediction import es_loes_fit
from groundtune.core.gauss_newton import GaussNewtonSettings, gauss_newton
from groundtune.core.loes import kinematic_alpha
from groundtune.core.metrics import zeta_omega_n
from groundtune.core.placement import FeedbackTerm, feedback_row
from groundtune.errors import DataError

__all__ = ["MeasuredResponse", "measured_response_from", "reclosed_measured",
           "measured_fit", "measured_changes", "place_gains_measured"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: 12 steps, forward differences of 1e-5 relative (gains under 0.1 as 0.1), stopping at a
#: step under 1e-7 relative; the two residuals must vanish to 1e-5
_SOLVER = GaussNewtonSettings(iterations=12, rel_step=1e-5, floor=0.1, tol=1e-7,
                              residual_tol=1e-5, what="measured placement")


@dataclass(frozen=True)
class MeasuredResponse:
    """The identifier's measured closed-loop response at the gains flown, per unit stick.

    Attributes
    ----------
    freq_hz : (M,) the band's excited frequencies [Hz].
    states : (M, 2) transient-corrected ``[alpha / eta, q / eta]`` (alpha from the kinematics
        when there is no vane).
    channels : the channels the identifier matched (the ES fit uses the same).
    """

    freq_hz: FloatArray
    states: ComplexArray
    channels: tuple[str, ...] = ("q", "az")

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, dtype=np.float64).reshape(-1)
        x = np.asarray(self.states, dtype=np.complex128)
        if x.shape != (f.size, 2) or f.size < 4 or not np.all(np.diff(f) > 0.0):
            raise DataError(f"a measured response needs >= 4 increasing frequencies and (M, 2) "
                            f"states, got {f.shape} and {x.shape}")
        object.__setattr__(self, "freq_hz", f)
        object.__setattr__(self, "states", x)
        object.__setattr__(self, "channels", tuple(self.channels))

    @property
    def omega_rad_s(self) -> FloatArray:
        """(M,) the frequencies [rad/s]."""
        return np.asarray(2.0 * math.pi * self.freq_hz, dtype=np.float64)

    @property
    def weights(self) -> FloatArray:
        """(M,) each point's share of log-frequency (the identifier's ``cells`` quadrature)."""
        return np.asarray(np.gradient(np.log(self.freq_hz)), dtype=np.float64)


def measured_response_from(freq_hz: FloatArray, response: ComplexArray,
                           channels: Sequence[str], band_hz: tuple[float, float],
                           v0_m_s: float) -> MeasuredResponse | None:
    """The :class:`MeasuredResponse` of a match's corrected responses ``(M, C)`` on
    ``channels`` (``q``, ``az`` [g], ``alpha``), the points inside ``band_hz``; None when
    alpha can be had neither from a vane nor from q and a_z, or fewer than 4 points remain."""
    f = np.asarray(freq_hz, dtype=np.float64)
    inside = (f >= band_hz[0] - 1e-9) & (f <= band_hz[1] + 1e-9)
    col = {c: np.asarray(response, dtype=np.complex128)[inside, n]
           for n, c in enumerate(channels)}
    if "q" not in col or np.count_nonzero(inside) < 4:
        return None
    s = 2j * math.pi * f[inside]
    if "alpha" in col:
        alpha = col["alpha"]
    elif "az" in col and v0_m_s > 0.0:
        alpha = kinematic_alpha(col["q"], col["az"], s, v0_m_s)
    else:
        return None
    return MeasuredResponse(f[inside], np.column_stack((alpha, col["q"])), tuple(channels))


def reclosed_measured(resp: MeasuredResponse, terms: Sequence[FeedbackTerm],
                      gains_flown: Sequence[float] | FloatArray,
                      gains: Sequence[float] | FloatArray) -> ComplexArray:
    """(M, 2) the measured response re-closed at ``gains``: ``G / (1 - dF G)`` (module doc)."""
    df = feedback_row(terms, gains, 2) - feedback_row(terms, gains_flown, 2)
    g = resp.states
    return np.asarray(g / (1.0 - g @ df)[:, None], dtype=np.complex128)


def measured_fit(resp: MeasuredResponse, terms: Sequence[FeedbackTerm],
                 gains_flown: Sequence[float] | FloatArray,
                 gains: Sequence[float] | FloatArray, start: FloatArray
                 ) -> tuple[FloatArray, FloatArray]:
    """``([zeta, omega_n], p)`` of the ES match (p = [theta, tau]) of the measured response
    re-closed at ``gains``, the match started at ``start`` ([theta (6), tau]).

    Raises
    ------
    IdentificationError
        The matched A has no short period (``det <= 0``) or the match fails.
    """
    x = reclosed_measured(resp, terms, gains_flown, gains)
    channels = [c for c in resp.channels if c in ("alpha", "q", "az")]
    p, _ = es_loes_fit(resp.omega_rad_s, x, np.asarray(start, dtype=np.float64), channels,
                       weights=resp.weights)
    return zeta_omega_n(p[:6]), p


def measured_changes(resp: MeasuredResponse, terms: Sequence[FeedbackTerm],
                     latest: Sequence[float], others: Sequence[Sequence[float]],
                     start: FloatArray) -> FloatArray:
    """``ES(G) - ES(G re-closed at k_i)`` (N, 2): the change of (zeta, omega_n) from each of
    ``others`` to ``latest``, the gains ``resp`` was measured at (``start``: the identified
    [theta, tau] there).

    Raises
    ------
    IdentificationError
        As :func:`measured_fit`.
    """
    at_latest, p0 = measured_fit(resp, terms, latest, latest, start)
    rows = [at_latest - measured_fit(resp, terms, latest, k, p0)[0] for k in others]
    return np.array(rows, dtype=np.float64).reshape(len(others), 2)


def place_gains_measured(resp: MeasuredResponse, terms: Sequence[FeedbackTerm],
                         gains_flown: Sequence[float], zeta: float, omega_n: float,
                         start: FloatArray, anchor: tuple[float, float],
                         gains_start: Sequence[float] | FloatArray) -> FloatArray:
    """Gains k solving ``anchor + ES(G re-closed at k) - ES(G) = (zeta, omega_n)`` by
    Gauss-Newton from ``gains_start`` (e.g. the poles' placement), each match warm-started
    from the one at the current gains.

    ``anchor``: (zeta, omega_n) at ``gains_flown`` (the identified or pooled estimate there);
    ``start``: the identified [theta, tau] at ``gains_flown``.

    Raises
    ------
    IdentificationError
        A match has no short period, the gains do not move the metrics, or Gauss-Newton
        (:func:`groundtune.core.gauss_newton.gauss_newton`) does not converge (the caller
        may fall back to the poles' placement).
    """
    k0 = np.asarray(gains_flown, dtype=np.float64)
    goal = np.array([zeta, omega_n], dtype=np.float64)
    at_k0, p0 = measured_fit(resp, terms, k0, k0, start)
    offset = np.asarray(anchor, dtype=np.float64) - at_k0 - goal

    def residual(k: FloatArray, p_start: FloatArray) -> tuple[FloatArray, FloatArray]:
        m, p = measured_fit(resp, terms, k0, k, p_start)
        return np.asarray((m + offset) / goal, dtype=np.float64), p

    return gauss_newton(residual, gains_start, p0, _SOLVER).x
