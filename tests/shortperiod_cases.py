"""Known-truth short-period cases for the identification tests (noise-free records, cached).

The truth is the open-loop Ultra Stick 120 short period of the paper (zeta 0.80, omega_n
7.3 rad/s) with the equivalent delay 0.049 s, simulated by ``groundtune.core.loes_sim`` (exact
integration of an input linear between samples of a 1 ms grid).
"""

from __future__ import annotations

import functools

import numpy as np

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.record import ShortPeriodRecord

THETA_TRUE = np.array([-4.0, 0.98, -0.3, -23.03, -7.68, -60.0])
TAU_TRUE_S = 0.049
GAINS_CLOSED = (-0.05, 0.06)  # (k_alpha, k_q) used only to form the elevator of a closed loop


def closed_loop_theta(k_alpha: float, k_q: float) -> np.ndarray:
    """theta of the loop delta = eta - k_alpha alpha - k_q q around THETA_TRUE's airframe.

    THETA_TRUE is read as the open-loop airframe with the elevator as input; feedback changes
    A by -B [k_alpha, k_q] and keeps B.
    """
    th = THETA_TRUE.copy()
    th[0] -= th[2] * k_alpha
    th[1] -= th[2] * k_q
    th[3] -= th[5] * k_alpha
    th[4] -= th[5] * k_q
    return th


@functools.lru_cache(maxsize=8)
def clean_record(
    duration_s: float = 10.0, closed: bool = False, tau_s: float = TAU_TRUE_S
) -> ShortPeriodRecord:
    """Noise-free record: multisine 0.1-2 Hz, 2 deg peak, 1 s lead and tail, 50 Hz."""
    spec = ExcitationSpec("multisine", float(np.deg2rad(2.0)), duration_s, 0.1, 2.0)
    gains = GAINS_CLOSED if closed else (0.0, 0.0)
    theta = closed_loop_theta(*gains) if closed else THETA_TRUE
    return simulate_loes(theta, tau_s, generate(spec, 0.001), dt_s=0.02, gains=gains)
