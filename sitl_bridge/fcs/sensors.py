"""Sensors: ideal airframe outputs plus seeded white Gaussian noise and optional biases."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sitl_bridge.model.plant import AirframeOutputs

__all__ = ["SensorSample", "SensorModel", "CHANNELS"]

CHANNELS: tuple[str, ...] = (
    "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "ax_g", "ay_g", "az_g",
    "airspeed_m_s", "altitude_m", "roll_rad", "pitch_rad", "yaw_rad",
)
_OUTPUT_FIELD = {"roll_rad": "roll_rad", "pitch_rad": "pitch_rad", "yaw_rad": "yaw_rad"}


@dataclass(frozen=True)
class SensorSample:
    """One sensor sample at vehicle time ``t_s`` [s].

    Angles [rad], rates [rad/s], specific forces [g] (body axes, z down: ≈ −1 g level),
    airspeed [m/s], altitude [m]; ``eta_rad`` the stick and ``delta_rad`` the elevator
    (noise-free), ``throttle`` [0–1].
    """

    t_s: float
    alpha_rad: float
    beta_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    ax_g: float
    ay_g: float
    az_g: float
    airspeed_m_s: float
    altitude_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    eta_rad: float
    delta_rad: float
    throttle: float


class SensorModel:
    """Adds noise ``sigma[ch] * N(0, 1)`` and ``bias[ch]`` to each channel.

    Parameters
    ----------
    sigma : standard deviation per channel (SI); missing channels are noise-free.
    biases : constant bias per channel (SI).
    rng : the generator all noise is drawn from.
    """

    def __init__(self, sigma: Mapping[str, float], biases: Mapping[str, float],
                 rng: np.random.Generator) -> None:
        unknown = (set(sigma) | set(biases)) - set(CHANNELS)
        if unknown:
            raise ValueError(f"unknown sensor channels {sorted(unknown)}; valid: {CHANNELS}")
        self._sigma = [float(sigma.get(c, 0.0)) for c in CHANNELS]
        self._bias = [float(biases.get(c, 0.0)) for c in CHANNELS]
        self._noisy = any(s != 0.0 for s in self._sigma)
        self._rng = rng

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw all further noise from ``rng``."""
        self._rng = rng

    def measure(self, t_s: float, y: AirframeOutputs, eta_rad: float, delta_rad: float,
                throttle: float) -> SensorSample:
        """A noisy sample of the true outputs ``y`` at ``t_s``."""
        true = (y.alpha_rad, y.beta_rad, y.p_rad_s, y.q_rad_s, y.r_rad_s, y.ax_g, y.ay_g,
                y.az_g, y.airspeed_m_s, y.altitude_m, y.roll_rad, y.pitch_rad, y.yaw_rad)
        if self._noisy:
            n = self._rng.standard_normal(len(CHANNELS)).tolist()
            vals = [v + b + s * e for v, b, s, e in zip(true, self._bias, self._sigma, n,
                                                        strict=True)]
        else:
            vals = [v + b for v, b in zip(true, self._bias, strict=True)]
        return SensorSample(t_s, vals[0], vals[1], vals[2], vals[3], vals[4], vals[5], vals[6],
                            vals[7], vals[8], vals[9], vals[10], vals[11], vals[12], eta_rad,
                            delta_rad, throttle)
