"""Start points of the equivalent-system match (:mod:`.es_match`): delay window and grid.

``tau`` on a grid over ``[0, max_delay]`` (or around a given start, :func:`delay_window`),
each with the linear equation-error fit of theta on the naive responses (alpha/eta
synthesised from q and a_z when no vane is used, :func:`equation_error_start`); the match runs
from the best :data:`STARTS` local minima of that cost over ``tau`` (``J`` is multimodal in
``tau``; :func:`start_points`) and keeps the lowest final cost; ``tau`` stays in its window.
The naive responses at weakly excited frequencies are mostly leakage and transient; when the
best fit is no stable short-period pair (det A <= 0 or trace A >= 0), the match runs again
from the starts of the well-excited points only (input power at least
:data:`START_POWER_FLOOR` of the largest, :func:`well_excited`) and keeps the lowest-cost valid
fit (a 5-sine record on 27 record harmonics: det A < 0 from the first starts, the truth within
1 % from these).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.freqresp import FrequencyResponses
from groundtune.core.loes import kinematic_alpha
from groundtune.errors import IdentificationError

__all__ = ["STARTS", "TAU_GRID_STEP_S", "START_POWER_FLOOR", "delay_window",
           "equation_error_start", "start_points", "well_excited"]

FloatArray = NDArray[np.float64]

TAU_GRID_STEP_S = 0.004
STARTS = 3  # local minima of the start cost over tau from which the match is run
START_POWER_FLOOR = 0.05  # the well-excited points' input power, relative to the largest


def equation_error_start(fr: FrequencyResponses, tau_s: float) -> tuple[FloatArray, float]:
    """theta by linear equation error on the naive responses at ``tau_s``, and its cost."""
    s = 1j * fr.omega
    g = {c: fr.response[:, i] for i, c in enumerate(fr.channels)}
    if "alpha" in g:
        g_alpha = g["alpha"]
    elif "az" in g:
        g_alpha = kinematic_alpha(g["q"], g["az"], s, fr.v0_m_s)
    else:
        raise IdentificationError("the match needs a_z or alpha beside q (channels given: "
                                  f"{', '.join(fr.channels)})")
    x = np.column_stack([g_alpha, g["q"], np.exp(-s * tau_s)])
    w = np.sqrt(fr.log_weight)[:, None]
    theta, cost = [], 0.0
    for z in (s * g_alpha, s * g["q"]):
        scale = w[:, 0] / np.abs(z)
        a = np.vstack([(x * scale[:, None]).real, (x * scale[:, None]).imag])
        b = np.concatenate([(z * scale).real, (z * scale).imag])
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        theta.extend(sol)
        cost += float(np.sum((a @ sol - b) ** 2))
    return np.asarray(theta, dtype=np.float64), cost


def delay_window(max_delay_s: float, tau_start_s: float | None) -> tuple[float, float]:
    """``[0, max_delay_s]``, or ``+-0.1 s`` around ``tau_start_s`` inside it [s]."""
    if tau_start_s is None:
        return 0.0, max_delay_s
    lo = max(0.0, tau_start_s - 0.1)
    return lo, min(max_delay_s, max(tau_start_s + 0.1, lo + 0.02))


def start_points(fr: FrequencyResponses, window: tuple[float, float]) -> list[FloatArray]:
    """The best :data:`STARTS` local minima over tau of the equation-error start's cost."""
    taus = np.arange(window[0], window[1] + 1e-12, TAU_GRID_STEP_S)
    fits = [equation_error_start(fr, float(t)) for t in taus]
    cost = np.array([c for _, c in fits])
    lower_left = np.concatenate([[True], cost[1:] <= cost[:-1]])
    lower_right = np.concatenate([cost[:-1] <= cost[1:], [True]])
    local = [int(i) for i in np.nonzero(lower_left & lower_right)[0]]
    best = sorted(local, key=lambda i: cost[i])[:STARTS]
    return [np.concatenate([fits[i][0], [taus[i]]]) for i in best]


def well_excited(fr: FrequencyResponses) -> FrequencyResponses:
    """``fr`` at the points whose input power is at least :data:`START_POWER_FLOOR` of the
    largest (for the starts only: the fields they read); ``fr`` itself when fewer than six."""
    power = np.abs(fr.input_f) ** 2
    keep = power >= START_POWER_FLOOR * float(np.max(power))
    if np.count_nonzero(keep) < 6 or np.all(keep):
        return fr
    return replace(fr, freq_hz=fr.freq_hz[keep], input_f=fr.input_f[keep],
                   output_f=fr.output_f[keep], response=fr.response[keep],
                   log_weight=fr.log_weight[keep])
