"""The truth: the equivalent-system match of the closed loop, linearized and nonlinear.

Definition (fixed, estimator-free): the short-period LOES (:class:`ShortPeriodLoes`, one
denominator, one free delay) matched jointly to the closed loop's q/η and a_z/η frequency
responses (α/η optional) on a fixed grid of 40 log-spaced points over the scenario's band, with
the MIL-STD-1797A mismatch cost; ζ and ωn from det/trace of the matched A.

- :func:`linear_truth`: the responses of the linearized loop (:mod:`.linear_loop`). This is the
  truth the tuner is judged by.
- :func:`nonlinear_truth`: the responses measured on the noise-free nonlinear loop with a long
  periodic multisine at the scenario's amplitude (:mod:`.measured`), interpolated onto the same
  grid (log-magnitude and unwrapped phase, linear in log f) and matched the same way: the
  confirmation, and the only truth available for a loop without a linear model.
- :func:`match_measured`: the same match for any measured response and any equivalent model
  (e.g. θ/θ_cmd of another pitch loop with :class:`SecondOrderCommand`).

Results are cached: the same arguments return the same object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig
from sitl_bridge.truth.equivalent_system import (
    DEFAULT_POINTS,
    EquivalentModel,
    EquivalentSystemMatch,
    ShortPeriodLoes,
    log_grid,
    match_frequency_response,
)
from sitl_bridge.truth.linear_loop import airframe_output_model, closed_loop_response
from sitl_bridge.truth.measured import (
    MeasurableLoop,
    MeasuredResponse,
    PeriodicExcitation,
    measure_frequency_response,
    quiet_config,
)

__all__ = ["TRUTH_RESPONSES", "DEFAULT_BAND_HZ", "NonlinearTruth", "linear_truth",
           "nonlinear_truth", "match_measured", "loes_starts", "interpolate_to_grid"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

TRUTH_RESPONSES: tuple[str, ...] = ("q", "az")
"""The responses the truth matches jointly (whatever signals an estimator uses)."""
DEFAULT_BAND_HZ: tuple[float, float] = (0.2, 2.0)
"""The paper scenario's identification band [Hz]."""
_GENERIC_START = (-6.0, 1.0, -2.0, -20.0, -5.0, -90.0, 0.05)


@dataclass(frozen=True)
class NonlinearTruth:
    """The match of the measured nonlinear loop, with the measurement it came from."""

    match: EquivalentSystemMatch
    measured: MeasuredResponse


def loes_starts(cfg: SimConfig, k_alpha: float, k_q: float) -> list[tuple[float, ...]]:
    """Starts for the short-period match: the airframe's (α, q) block with the SAS closed
    around it and the equivalent delay, then a generic one."""
    plant = airframe_output_model(cfg)
    model = plant.model
    names = model.state_names
    iw, iq = names.index("w"), names.index("q")
    v0 = cfg.airspeed_m_s
    a = model.a
    b = plant.b_elevator
    la, lq, le = a[iw, iw], a[iw, iq] / v0, b[iw] / v0
    ma, mq, me = a[iq, iw] * v0, a[iq, iq], b[iq]
    physical = (la - le * k_alpha, lq - le * k_q, le, ma - me * k_alpha, mq - me * k_q, me,
                cfg.equivalent_delay_s)
    return [tuple(float(v) for v in physical), _GENERIC_START]


def _check_band(band_hz: Sequence[float]) -> tuple[float, float]:
    if len(band_hz) != 2:
        raise ScenarioError(f"band must be (f_min, f_max) [Hz], got {band_hz!r}")
    band = (float(band_hz[0]), float(band_hz[1]))
    log_grid(band)  # validates
    return band


def linear_truth(cfg: SimConfig, band_hz: Sequence[float] = DEFAULT_BAND_HZ, *,
                 k_alpha: float | None = None, k_q: float | None = None,
                 responses: Sequence[str] = TRUTH_RESPONSES, n_points: int = DEFAULT_POINTS,
                 fcs_aliases: int = 0) -> EquivalentSystemMatch:
    """The truth from the linearized loop at the SAS gains (default: ``cfg``'s).

    Parameters
    ----------
    cfg : flight condition, FCS rate, actuator, delay (noise settings are irrelevant).
    band_hz : the scenario's identification band [Hz].
    k_alpha, k_q : SAS gains [rad/rad], [s].
    responses : matched jointly; any of ``alpha``, ``q``, ``az``.
    n_points : points of the log grid.
    fcs_aliases : alias pairs of the sampled loop (0: continuous hold; see linear_loop).
    """
    ka = cfg.k_alpha if k_alpha is None else float(k_alpha)
    kq = cfg.k_q if k_q is None else float(k_q)
    key = replace(quiet_config(cfg), k_alpha=ka, k_q=kq)
    return _linear_truth(key, _check_band(band_hz), tuple(responses), int(n_points),
                         int(fcs_aliases))


@lru_cache(maxsize=1024)
def _linear_truth(cfg: SimConfig, band: tuple[float, float], responses: tuple[str, ...],
                  n_points: int, fcs_aliases: int) -> EquivalentSystemMatch:
    omega = log_grid(band, n_points)
    g = closed_loop_response(cfg, omega, responses, fcs_aliases=fcs_aliases)
    model = ShortPeriodLoes(cfg.airspeed_m_s)
    return match_frequency_response(omega, g, model, loes_starts(cfg, cfg.k_alpha, cfg.k_q),
                                    method="linearized loop", band_hz=band)


def interpolate_to_grid(freqs_hz: Sequence[float], values: ComplexArray, omega_rad_s: FloatArray
                        ) -> ComplexArray:
    """Measured response at the harmonics → the grid (log|G| and unwrapped ∠G linear in log f)."""
    f = np.asarray(freqs_hz, dtype=np.float64)
    x = np.log(np.asarray(omega_rad_s, dtype=np.float64) / (2.0 * math.pi))
    if x[0] < math.log(f[0]) - 1e-9 or x[-1] > math.log(f[-1]) + 1e-9:
        raise ScenarioError(f"the grid {np.exp(x[0]):.4g}-{np.exp(x[-1]):.4g} Hz is not inside "
                            f"the measured harmonics {f[0]:.4g}-{f[-1]:.4g} Hz")
    lf = np.log(f)
    mag = np.interp(x, lf, np.log(np.abs(values)))
    phase = np.interp(x, lf, np.unwrap(np.angle(values)))
    return np.asarray(np.exp(mag + 1j * phase), dtype=np.complex128)


def match_measured(measured: MeasuredResponse, band_hz: Sequence[float],
                   model: EquivalentModel, starts: Sequence[Sequence[float]], *,
                   responses: Sequence[str] | None = None, n_points: int = DEFAULT_POINTS
                   ) -> EquivalentSystemMatch:
    """The equivalent-system match of a measured response on the fixed log grid.

    ``responses`` (default: all measured) name measured outputs that are also model responses.
    """
    band = _check_band(band_hz)
    omega = log_grid(band, n_points)
    names = tuple(measured.outputs if responses is None else responses)
    data = {r: interpolate_to_grid(measured.freqs_hz, measured.response(r), omega)
            for r in names}
    amp = math.degrees(measured.excitation.amplitude_rad)
    return match_frequency_response(omega, data, model, starts, band_hz=band,
                                    method=f"noise-free nonlinear loop, periodic multisine "
                                           f"{amp:.3g} deg")


def nonlinear_truth(cfg: SimConfig, gains: Mapping[str, float],
                    band_hz: Sequence[float] = DEFAULT_BAND_HZ, *, amplitude_rad: float,
                    responses: Sequence[str] = TRUTH_RESPONSES,
                    excitation: PeriodicExcitation | None = None,
                    n_points: int = DEFAULT_POINTS,
                    simulation: Callable[[SimConfig], MeasurableLoop] | None = None,
                    gain_setter: Callable[[Any, Mapping[str, float]], None] | None = None
                    ) -> NonlinearTruth:
    """The truth confirmed on the noise-free nonlinear loop at the named ``gains``.

    ``amplitude_rad`` is the peak stick (the scenario's); ``excitation`` overrides the period
    settings (its amplitude is then replaced by ``amplitude_rad``). ``simulation`` and
    ``gain_setter`` plug in another loop (see :func:`measure_frequency_response`); the LOES
    start uses the SAS gains among ``gains`` (0 when absent).
    """
    exc = PeriodicExcitation(float(amplitude_rad)) if excitation is None else PeriodicExcitation(
        float(amplitude_rad), excitation.period_s, excitation.periods, excitation.discard)
    args = (quiet_config(cfg), tuple(sorted((str(k), float(v)) for k, v in gains.items())),
            _check_band(band_hz), exc, tuple(responses), int(n_points))
    if simulation is None and gain_setter is None:
        return _nonlinear_cached(*args)
    return _nonlinear(*args, simulation, gain_setter)


@lru_cache(maxsize=128)
def _nonlinear_cached(cfg: SimConfig, gains: tuple[tuple[str, float], ...],
                      band: tuple[float, float], exc: PeriodicExcitation,
                      responses: tuple[str, ...], n_points: int) -> NonlinearTruth:
    return _nonlinear(cfg, gains, band, exc, responses, n_points, None, None)


def _nonlinear(cfg: SimConfig, gains: tuple[tuple[str, float], ...], band: tuple[float, float],
               exc: PeriodicExcitation, responses: tuple[str, ...], n_points: int,
               simulation: Callable[[SimConfig], MeasurableLoop] | None,
               gain_setter: Callable[[Any, Mapping[str, float]], None] | None
               ) -> NonlinearTruth:
    named = dict(gains)
    measured = measure_frequency_response(cfg, named, band, exc, outputs=responses,
                                          simulation=simulation, gain_setter=gain_setter)
    ka, kq = named.get("SAS_KALPHA", 0.0), named.get("SAS_KQ", 0.0)
    starts = [linear_truth(cfg, band, k_alpha=ka, k_q=kq, responses=responses,
                           n_points=n_points).parameters, *loes_starts(cfg, ka, kq)]
    match = match_measured(measured, band, ShortPeriodLoes(cfg.airspeed_m_s), starts,
                           n_points=n_points)
    return NonlinearTruth(match, measured)
