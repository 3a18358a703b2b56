"""A small stand-in for :class:`sitl_bridge.sim.Simulation` (same interface, linear physics).

A linear two-state short period (alpha, q) with ζ = 0.80, ωn = 7.30 rad/s open loop, the SAS of
docs/contracts.md, a first-order actuator, seeded white sensor noise and a scripted pilot
playing the excitation shapes of :mod:`groundtune.core.excitation`.
It exists so that the MAVLink endpoint can be tested fast and without the 6-DOF model; the
numbers are plausible, not the Ultra Stick's. Select it with ``SitlServer(..., sim=StandinSim())``
or ``serve --standin`` (the CLI otherwise always uses the real Simulation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from groundtune.core.excitation import ExcitationSignal, ExcitationSpec, generate, sample
from sitl_bridge.fcs.sensors import SensorSample as StandinSample  # the same fields

G0 = 9.80665


@dataclass(frozen=True)
class StandinTrim:
    """Trim of the stand-in."""

    alpha_rad: float = 0.035
    delta_trim_rad: float = 0.02
    throttle: float = 0.45


class StandinSim:
    """Linear short-period stand-in with the Simulation interface of docs/contracts.md.

    Parameters
    ----------
    config : object, optional
        Anything with SimConfig's attribute names (airspeed_m_s, altitude_m, fcs_rate_hz,
        sensor_rate_hz, noise_scale, k_alpha, k_q, actuator_tau_s); defaults used if absent.
    seed : int
        Seed of the sensor noise.
    """

    def __init__(self, config: object | None = None, *, seed: int = 0) -> None:
        def cfg(name: str, default: float) -> float:
            return float(getattr(config, name, default))

        self._v = cfg("airspeed_m_s", 24.384)
        self._alt = cfg("altitude_m", 304.8)
        self._dt_fcs = 1.0 / cfg("fcs_rate_hz", 50.0)
        self._noise = cfg("noise_scale", 1.0)
        self._gains = (cfg("k_alpha", 0.0), cfg("k_q", 0.0))
        tau = cfg("actuator_tau_s", 0.020)
        self._rng = np.random.default_rng(seed)
        self.trim = StandinTrim()
        # states: alpha dev, q, theta dev, delta dev (actuator); input: delta command dev
        a = np.array([[-2.0, 1.0, 0.0, -0.2], [-33.93, -9.68, 0.0, -40.0],
                      [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, -1.0 / tau]])
        b = np.array([0.0, 0.0, 0.0, 1.0 / tau])
        m = np.zeros((5, 5))
        m[:4, :4], m[:4, 4] = a * self._dt_fcs, b * self._dt_fcs
        e = expm(m)
        self._phi: NDArray[np.float64] = e[:4, :4]
        self._gam: NDArray[np.float64] = e[:4, 4]
        self._a = a
        self._x: NDArray[np.float64] = np.zeros(4)
        self._steps = 0
        self._stick = 0.0
        self._exc: ExcitationSignal | None = None
        self._exc_t0 = 0.0
        self._eta = 0.0
        self._cmd = 0.0
        self._sample = self._measure()

    @property
    def time_s(self) -> float:
        """Vehicle time since boot [s] (a multiple of the FCS period)."""
        return self._steps * self._dt_fcs

    @property
    def gains(self) -> tuple[float, float]:
        """(k_alpha [rad/rad], k_q [s])."""
        return self._gains

    @property
    def excitation_active(self) -> bool:
        """True while the scripted pilot plays."""
        return self._exc is not None

    def set_gains(self, k_alpha: float, k_q: float) -> None:
        """Set the SAS gains (used from the next FCS step)."""
        self._gains = (float(k_alpha), float(k_q))

    def set_pilot_stick(self, eta_rad: float) -> None:
        """Hold the pilot stick [rad of elevator command]."""
        self._stick = float(eta_rad)

    def start_excitation(self, spec: ExcitationSpec) -> None:
        """Start the scripted pilot now: ``spec`` as groundtune.core.excitation generates it
        (the shapes the real simulation plays), sampled at the FCS steps."""
        self._exc, self._exc_t0 = generate(spec, self._dt_fcs), self.time_s

    def sensors(self) -> StandinSample:
        """Latest noisy sample (taken at the last FCS step)."""
        return self._sample

    def advance(self, dt_s: float) -> None:
        """Advance by ``dt_s`` [s]: whole FCS steps whose time is reached (1 µs tolerance)."""
        target = self.time_s + dt_s
        while (self._steps + 1) * self._dt_fcs <= target + 1e-6:
            self._fcs_step()

    def _fcs_step(self) -> None:
        exc = 0.0
        if self._exc is not None:
            t = self.time_s - self._exc_t0
            if t >= float(self._exc.t_s[-1]):
                self._exc = None
            else:
                exc = float(sample(self._exc, t))
        self._eta = self._stick + exc
        k_a, k_q = self._gains
        self._cmd = self._eta - k_a * self._x[0] - k_q * self._x[1]
        self._cmd = max(-0.43, min(0.43, self._cmd))
        self._x = self._phi @ self._x + self._gam * self._cmd
        self._steps += 1
        self._sample = self._measure()

    def _measure(self) -> StandinSample:
        n = self._noise * self._rng.standard_normal(6)
        alpha, q, theta, delta = (float(v) for v in self._x)
        alpha_dot = float(self._a[0] @ self._x)
        az = -1.0 + self._v * (alpha_dot - q) / G0
        trim = self.trim
        return StandinSample(
            t_s=self.time_s, alpha_rad=trim.alpha_rad + alpha + 0.0026 * n[0], beta_rad=0.0,
            p_rad_s=0.0, q_rad_s=q + 0.0017 * n[1], r_rad_s=0.0, ax_g=0.02, ay_g=0.0,
            az_g=az + 0.01 * n[2], airspeed_m_s=self._v + 0.05 * n[3],
            altitude_m=self._alt + 0.1 * n[4], roll_rad=0.0,
            pitch_rad=trim.alpha_rad + theta + 0.0017 * n[5], yaw_rad=0.0,
            eta_rad=self._eta, delta_rad=trim.delta_trim_rad + delta, throttle=trim.throttle)
