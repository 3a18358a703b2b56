"""Frequency responses of the linearized closed loop: airframe, SAS, FCS hold, delay, actuator.

The airframe is the 12-state central-difference linearization at the trim
(:func:`sitl_bridge.model.linearization.linearize`) with the sensed outputs linearized the same
way (α, q, a_z [g, body z down], θ, from ``Plant.outputs``, elevator feed-through included).
The SAS δ_c = η − k_α α − k_q q runs at the FCS rate on samples of η, α and q; its command is
held (zero-order hold), delayed by T_d and lagged by the actuator τ_a:

    H(s) = (1 − e^{−sT})/(sT) · e^{−sT_d}/(τ_a s + 1),   L(s) = (k_α P_α(s) + k_q P_q(s)) H(s),
    y/η (jω) = P_y(jω) H(jω) / (1 + L*(jω)),   L*(jω) = Σ_{|k| ≤ K} L(jω + j k ω_s).

K = 0 is the usual continuous approximation of the hold; K > 0 adds the sampled loop's aliases
(the exact sampled-data response at the input frequency of a band-limited stick). Responses:
``alpha`` [rad/rad], ``q`` [(rad/s)/rad], ``az`` [g/rad], ``theta`` [rad/rad], ``delta``
(elevator) [rad/rad].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig
from sitl_bridge.model.linearization import LinearModel, linearize
from sitl_bridge.model.plant import NO_GUST, AirframeOutputs, TrimResult
from sitl_bridge.sim import default_plant, default_trim

__all__ = ["AirframeOutputModel", "airframe_output_model", "closed_loop_response",
           "open_loop_model", "RESPONSES"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_OUTPUT_FIELDS = {"alpha": "alpha_rad", "q": "q_rad_s", "az": "az_g", "theta": "pitch_rad"}
RESPONSES: tuple[str, ...] = (*_OUTPUT_FIELDS, "delta")
_STATE_STEP = {"u": 1e-3, "v": 1e-3, "w": 1e-3, "p": 1e-4, "q": 1e-4, "r": 1e-4}


@dataclass(frozen=True)
class AirframeOutputModel:
    """ẋ = A x + b δ, y = c_y x + d_y δ about the trim, for the outputs in ``outputs``."""

    model: LinearModel
    b_elevator: FloatArray
    outputs: tuple[str, ...]
    c: FloatArray
    d: FloatArray

    def elevator_response(self, s: ComplexArray) -> dict[str, ComplexArray]:
        """y/δ at the Laplace points ``s`` for every output."""
        a = self.model.a
        eye = np.eye(a.shape[0])
        out = np.empty((len(self.outputs), s.size), dtype=np.complex128)
        for k, sk in enumerate(s):
            x = np.linalg.solve(sk * eye - a, self.b_elevator)
            out[:, k] = self.c @ x + self.d
        return {name: out[i] for i, name in enumerate(self.outputs)}


@lru_cache(maxsize=16)
def _trim(airspeed_m_s: float, altitude_m: float, advance_ratio: float) -> TrimResult:
    return default_trim(airspeed_m_s, altitude_m, advance_ratio)


def open_loop_model(cfg: SimConfig) -> LinearModel:
    """12-state linearization of the default airframe at the configuration's trim."""
    return airframe_output_model(cfg).model


def airframe_output_model(cfg: SimConfig) -> AirframeOutputModel:
    """The linearized airframe with its sensed outputs at ``cfg``'s trim (cached)."""
    return _output_model(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)


@lru_cache(maxsize=16)
def _output_model(airspeed_m_s: float, altitude_m: float, advance_ratio: float
                  ) -> AirframeOutputModel:
    plant = default_plant(advance_ratio)
    trim = _trim(airspeed_m_s, altitude_m, advance_ratio)
    model = linearize(plant, trim)
    x0, u0 = list(trim.state), list(trim.inputs)
    fields = tuple(_OUTPUT_FIELDS.values())

    def y(x: Sequence[float], u: Sequence[float]) -> FloatArray:
        out: AirframeOutputs = plant.outputs(x, u, NO_GUST)
        return np.array([getattr(out, f) for f in fields], dtype=np.float64)

    c = np.zeros((len(fields), len(x0)))
    for j, name in enumerate(plant.state_names):
        h = _STATE_STEP.get(name, 1e-5)
        xp, xm = list(x0), list(x0)
        xp[j] += h
        xm[j] -= h
        c[:, j] = (y(xp, u0) - y(xm, u0)) / (2.0 * h)
    ie = plant.input_names.index("elevator")
    up, um = list(u0), list(u0)
    up[ie] += 1e-5
    um[ie] -= 1e-5
    d = (y(x0, up) - y(x0, um)) / 2e-5
    b = np.asarray(model.b[:, model.input_names.index("elevator")], dtype=np.float64)
    return AirframeOutputModel(model, b, tuple(_OUTPUT_FIELDS), c, d)


def _hold_delay_actuator(cfg: SimConfig, s: ComplexArray) -> ComplexArray:
    ts = 1.0 / cfg.fcs_rate_hz
    zoh = (1.0 - np.exp(-s * ts)) / (s * ts)
    return np.asarray(zoh * np.exp(-s * cfg.transport_delay_s) / (cfg.actuator_tau_s * s + 1.0),
                      dtype=np.complex128)


def _loop_gain(plant: AirframeOutputModel, cfg: SimConfig, k_alpha: float, k_q: float,
               s: ComplexArray) -> ComplexArray:
    p = plant.elevator_response(s)
    return np.asarray((k_alpha * p["alpha"] + k_q * p["q"]) * _hold_delay_actuator(cfg, s),
                      dtype=np.complex128)


def closed_loop_response(cfg: SimConfig, omega_rad_s: FloatArray,
                         responses: Sequence[str] = ("alpha", "q", "az"), *,
                         k_alpha: float | None = None, k_q: float | None = None,
                         fcs_aliases: int = 0) -> dict[str, ComplexArray]:
    """Closed-loop stick responses of the linearized loop at ``omega_rad_s`` [rad/s].

    Parameters
    ----------
    cfg : flight condition, FCS rate, actuator and delay (gains from it unless given).
    omega_rad_s : frequencies [rad/s].
    responses : any of :data:`RESPONSES`.
    k_alpha, k_q : SAS gains [rad/rad], [s] (default: ``cfg``'s).
    fcs_aliases : K, the number of alias pairs of the sampled loop gain (0: continuous ZOH).
    """
    unknown = [r for r in responses if r not in RESPONSES]
    if unknown:
        raise ScenarioError(f"unknown response(s) {unknown}; valid: {', '.join(RESPONSES)}")
    if fcs_aliases < 0:
        raise ScenarioError(f"fcs_aliases must be >= 0, got {fcs_aliases!r}")
    ka = cfg.k_alpha if k_alpha is None else float(k_alpha)
    kq = cfg.k_q if k_q is None else float(k_q)
    plant = airframe_output_model(cfg)
    omega = np.asarray(omega_rad_s, dtype=np.float64)
    s: ComplexArray = (1j * omega).astype(np.complex128)
    omega_s = 2.0 * np.pi * cfg.fcs_rate_hz
    loop = np.zeros(s.size, dtype=np.complex128)
    for k in range(-fcs_aliases, fcs_aliases + 1):
        loop += _loop_gain(plant, cfg, ka, kq, s + 1j * k * omega_s)
    forward = _hold_delay_actuator(cfg, s) / (1.0 + loop)
    p = plant.elevator_response(s)
    out: dict[str, ComplexArray] = {}
    for r in responses:
        out[r] = forward if r == "delta" else p[r] * forward
    return out
