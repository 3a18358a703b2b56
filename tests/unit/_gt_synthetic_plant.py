"""A synthetic closed-loop short period with analytically known metrics, for tuner tests.

Open loop: zeta = 0.80, omega_n = 7.30 rad/s (the paper's airframe values). SAS
``delta = eta - k_alpha*alpha - k_q*q``, so ``A_cl(k) = A - b [k_alpha, k_q]``. The "identified"
metrics are the exact ones plus Gaussian noise of known covariance R; the identified model can
be given a known error (b scaled) so that pole placement misses and Gauss-Newton has work.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import fsolve

from groundtune.core.placement import FeedbackTerm, LinearModel
from groundtune.core.safety import SafetyLimits
from groundtune.core.tuner import MetricEstimate, Observation, TunerConfig

A_OL = np.array([[-2.0, 1.0], [-33.93, -9.68]])
B = np.array([-0.1, -40.0])
FEEDBACK = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
NAMES = ("zeta", "omega_n_rad_s")
GAINS = ("SAS_KALPHA", "SAS_KQ")
TAU_S = 0.049


def a_closed(k: Sequence[float]) -> np.ndarray:
    """Closed-loop A at gains k."""
    return A_OL - np.outer(B, np.asarray(k, dtype=float))


def true_metrics(k: Sequence[float]) -> np.ndarray:
    """Exact [zeta, omega_n] at gains k (det/trace)."""
    a = a_closed(k)
    wn = math.sqrt(np.linalg.det(a))
    return np.array([-np.trace(a) / (2.0 * wn), wn])


def gains_for(zeta: float, omega_n: float) -> np.ndarray:
    """The exact gains giving (zeta, omega_n), by root finding (independent of the tuner)."""
    sol = fsolve(lambda k: true_metrics(k) - [zeta, omega_n], x0=[0.0, 0.05], xtol=1e-13)
    return np.asarray(sol)


@dataclass
class NoisyPlant:
    """Flies a 'maneuver' at gains k: exact metrics + N(0, R), optional model error."""

    rel_sigma: tuple[float, float] = (0.025, 0.02)
    b_error: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.flown: list[tuple[float, ...]] = []

    def cov(self, gamma: np.ndarray) -> np.ndarray:
        return np.diag((np.asarray(self.rel_sigma) * gamma) ** 2)

    def fly(self, gains: Sequence[float]) -> Observation:
        self.flown.append(tuple(gains))
        gamma = true_metrics(gains)
        r = self.cov(gamma)
        noisy = gamma + self.rng.multivariate_normal(np.zeros(2), r)
        model = LinearModel(a_closed(gains), B * self.b_error)
        return Observation(MetricEstimate(NAMES, noisy, r), tau_s=TAU_S, tau_se_s=0.001,
                           model=model, input_rms_rad=0.02)


def config(**overrides: object) -> TunerConfig:
    """The paper-like tuner configuration on the synthetic plant."""
    base: dict[str, object] = dict(
        gain_names=GAINS, metric_names=NAMES, targets=(0.7, 5.0), thresholds=(0.02, 0.02),
        lower=(-1.0, -0.3), upper=(1.0, 0.3), max_step=(0.3, 0.1),
        perturbation_floor=(0.002, 0.001), feedback=FEEDBACK, max_maneuvers=12,
    )
    base.update(overrides)
    return TunerConfig(**base)  # type: ignore[arg-type]


def limits(**overrides: object) -> SafetyLimits:
    """Safety limits matching :func:`config`."""
    base: dict[str, object] = dict(gain_names=GAINS, lower=(-1.0, -0.3), upper=(1.0, 0.3),
                                   max_step=(0.3, 0.1))
    base.update(overrides)
    return SafetyLimits(**base)  # type: ignore[arg-type]
