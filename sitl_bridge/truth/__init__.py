"""The truth oracle: the closed-loop short-period metrics the tuner is judged by.

A LOES is only an equivalent of the higher-order loop (actuator lag, transport delay, FCS
sampling, the nonlinear 6-DOF airframe), so the truth is a fixed definition that comes from no
estimator: the **equivalent-system match** (MIL-STD-1797A practice) of the closed loop's q/η and
a_z/η frequency responses jointly — one 2-state short-period LOES, one free delay — on 40
log-spaced points over the scenario's band, cost Σ (20 log₁₀|G/Ĝ|)² + 0.01745 (∠G − ∠Ĝ [deg])²
reported per point; ζ, ωn from det/trace of the matched A. Computed from the linearized loop
(airframe, SAS, FCS hold, transport delay, actuator lag) and confirmed on the noise-free
nonlinear loop (long periodic multisine at the scenario's amplitude).

Modules: :mod:`.equivalent_system` (models, cost, match), :mod:`.linear_loop` (the linearized
loop's responses), :mod:`.measured` (frequency responses of the nonlinear loop for any named
gains and signals), :mod:`.oracle` (the truth from each), :mod:`.scenario_settings` (band,
condition and amplitude from a scenario file). Nothing here imports groundtune's identifier; the
identifier's own noise-free limit ("estimator limit") is a diagnostic in
``groundtune.evaluation.estimator_limit``.

:func:`truth` keeps the call the evaluation harness makes (``truth(k_alpha, k_q, config=...,
excitation=..., options=..., lead_s=..., tail_s=...)``) and returns the new truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from sitl_bridge.config import SimConfig
from sitl_bridge.model.linearization import AirframeModes, airframe_modes
from sitl_bridge.truth.equivalent_system import (
    EquivalentSystemMatch,
    SecondOrderCommand,
    ShortPeriodLoes,
    log_grid,
    match_frequency_response,
)
from sitl_bridge.truth.linear_loop import closed_loop_response, open_loop_model
from sitl_bridge.truth.measured import (
    MeasuredResponse,
    PeriodicExcitation,
    measure_frequency_response,
    quiet_config,
)
from sitl_bridge.truth.oracle import (
    DEFAULT_BAND_HZ,
    TRUTH_RESPONSES,
    NonlinearTruth,
    linear_truth,
    match_measured,
    nonlinear_truth,
)

__all__ = ["TruthResult", "truth", "linear_truth", "nonlinear_truth", "match_measured",
           "measure_frequency_response", "closed_loop_response", "open_loop_model",
           "EquivalentSystemMatch", "ShortPeriodLoes", "SecondOrderCommand", "PeriodicExcitation",
           "MeasuredResponse", "NonlinearTruth", "match_frequency_response", "log_grid",
           "TRUTH_RESPONSES", "DEFAULT_BAND_HZ", "band_from"]


@dataclass(frozen=True)
class TruthResult:
    """The truth at one set of SAS gains.

    Attributes
    ----------
    k_alpha, k_q : the gains [rad/rad], [s].
    metrics, metric_names : (ζ, ωn [rad/s]) of the match.
    theta, theta_names : the matched LOES parameters [L_α, L_q, L_η, M_α, M_q, M_η].
    tau_s : the matched equivalent delay [s].
    poles : eigenvalues of the matched A [rad/s].
    match : the equivalent-system match of the linearized loop (cost, band, grid, method).
    open_loop : bare-airframe modes at the trim.
    confirmation : the same match on the noise-free nonlinear loop (None unless asked for).
    error : always None (kept for callers of the former result).
    """

    k_alpha: float
    k_q: float
    metrics: tuple[float, float]
    metric_names: tuple[str, ...]
    theta: tuple[float, ...]
    theta_names: tuple[str, ...]
    tau_s: float
    poles: tuple[complex, ...]
    match: EquivalentSystemMatch
    open_loop: AirframeModes
    confirmation: EquivalentSystemMatch | None = None
    error: str | None = None

    @property
    def zeta(self) -> float:
        """Damping ratio of the truth."""
        return self.metrics[0]

    @property
    def omega_n(self) -> float:
        """Natural frequency of the truth [rad/s]."""
        return self.metrics[1]

    @property
    def cost(self) -> float:
        """Mismatch cost per frequency point of the match."""
        return self.match.cost

    @property
    def fr_match(self) -> EquivalentSystemMatch:
        """The match (the former result's name for it)."""
        return self.match


def band_from(options: Any = None, excitation: Any = None) -> tuple[float, float]:
    """The band [Hz]: ``options.band_hz`` (identification settings), else the excitation's
    (f_min_hz, f_max_hz), else :data:`DEFAULT_BAND_HZ`."""
    band = getattr(options, "band_hz", None)
    if band is not None:
        return float(band[0]), float(band[1])
    if excitation is not None:
        return float(excitation.f_min_hz), float(excitation.f_max_hz)
    return DEFAULT_BAND_HZ


def truth(k_alpha: float, k_q: float, *, config: SimConfig | None = None,
          excitation: Any = None, options: Any = None, lead_s: float = 1.0,
          tail_s: float = 1.0, band_hz: tuple[float, float] | None = None,
          responses: tuple[str, ...] = TRUTH_RESPONSES, confirm: bool = False) -> TruthResult:
    """The truth at SAS gains ``(k_alpha [rad/rad], k_q [s])``.

    Parameters
    ----------
    config : flight condition and FCS (its gains, noise and turbulence are ignored).
    excitation : the scenario's excitation; only its amplitude is used (for ``confirm``) and its
        band when no other is given. Its shape, length, ``lead_s`` and ``tail_s`` do not change
        the truth (accepted so that the former call keeps working).
    options : identification settings; only ``options.band_hz`` is read (a held delay is
        ignored: the truth's delay is always free).
    band_hz : the band [Hz], overriding ``options`` and ``excitation``.
    responses : matched jointly (default q and a_z).
    confirm : also run the nonlinear confirmation at the excitation's amplitude (default 1°).
    """
    del lead_s, tail_s  # part of the former call; the truth does not depend on them
    cfg = quiet_config(SimConfig() if config is None else config)
    cfg = replace(cfg, k_alpha=float(k_alpha), k_q=float(k_q))
    band = band_hz if band_hz is not None else band_from(options, excitation)
    amp = (float(getattr(excitation, "amplitude_rad", math.radians(1.0))) if confirm
           else math.nan)
    return _truth_cached(cfg, (float(band[0]), float(band[1])), tuple(responses), amp)


@lru_cache(maxsize=1024)
def _truth_cached(cfg: SimConfig, band: tuple[float, float], responses: tuple[str, ...],
                  confirm_amplitude_rad: float) -> TruthResult:
    match = linear_truth(cfg, band, responses=responses)
    confirmation = None
    if math.isfinite(confirm_amplitude_rad):
        gains = {"SAS_KALPHA": cfg.k_alpha, "SAS_KQ": cfg.k_q}
        confirmation = nonlinear_truth(cfg, gains, band, amplitude_rad=confirm_amplitude_rad,
                                       responses=responses).match
    a = ShortPeriodLoes.a_matrix(np.asarray(match.parameters, dtype=np.float64))
    poles = tuple(complex(p) for p in np.linalg.eigvals(a))
    return TruthResult(cfg.k_alpha, cfg.k_q, (match.zeta, match.omega_n),
                       match.metric_names, match.theta, match.parameter_names[:-1],
                       match.tau_s, poles, match, airframe_modes(open_loop_model(cfg)),
                       confirmation)
