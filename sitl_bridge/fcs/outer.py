"""Outer loops that keep the SITL at its test condition: an autothrottle and a "safety pilot".

A real tuning flight is flown at a test condition held between maneuvers by an autopilot's outer
loops or a safety pilot; the maneuvers themselves are flown open loop on top of a constant stick.
These two discrete-time loops (run at the FCS rate, from the measured sensors) play those roles.

- :class:`Autothrottle` (always active): a PI airspeed hold with an optional energy term,
  ``c = δt_trim + k_p e + k_i ∫e``, ``e = (V_ref − V_f) + w (g/V_ref)(h_ref − h_f)``, where
  ``V_f``, ``h_f`` are the measured airspeed and altitude through a first-order filter (τ_f).
  A pure airspeed hold (w = 0) makes the airplane sink during large maneuvers: their rectified
  pitching moment lowers the mean α, and holding V at a lower α costs lift (measured: −31 m per
  2° multisine at the tuned gains). The throttle follows ``c`` (clipped to 0–1) through a
  first-order ESC/motor lag τ_T (the notes' "total τ = 0.15 s"). The integrator stops while the
  command is saturated (anti-windup). Thrust acts along body x through the CG, so it does not
  enter the short-period LOES (α, q, a_z from the stick).
- :class:`SafetyPilot` (between maneuvers only): a slow pitch-attitude hold with altitude and
  airspeed corrections, acting **through the stick** η (positive = push, as elevator command):
  ``θ_ref = θ_trim − clip(k_h (h − h_ref), ±θ_lim)``,
  ``η_cmd = clip(k_θ (θ − θ_ref) − k_V (V − V_ref), ±η_lim)`` (each error through a small
  deadband, as a pilot ignores sensor noise: zero stick at trim), and the stick follows ``η_cmd``
  through a first-order "neuromuscular" lag τ_p. Its bandwidth (≈ 1 rad/s attitude, ≈ 0.1 rad/s
  altitude) is far below the short period (5–7 rad/s). While frozen (an excitation plays, or it
  ended or a manual stick input changed less than ``release_s`` ago) its stick contribution no
  longer follows the sensors: it fades to zero with ``fade_tau_s`` (0: held at its last value),
  so the maneuver is flown on a constant (or slowly, smoothly decaying) stick; on release it
  continues from there (no step). The stick it adds is part of the recorded stick η. Holding the
  last value for a whole 13-s maneuver turned the sampled loop unstable (a correction meant for
  seconds acts for 12 s); fading avoids it.

Neither loop touches the SAS gains. Both are deterministic functions of the sensor samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["AutothrottleSpec", "Autothrottle", "SafetyPilotSpec", "SafetyPilot"]


_G0 = 9.80665


def _clip(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def _deadband(x: float, band: float) -> float:
    """``x`` less the band ``±band`` (continuous, zero inside it)."""
    return x - band if x > band else (x + band if x < -band else 0.0)


def _lag_weight(dt_s: float, tau_s: float) -> float:
    """Exact discrete weight ``1 − exp(−dt/τ)`` of a first-order lag (1 when τ = 0)."""
    return 1.0 if tau_s <= 0.0 else 1.0 - math.exp(-dt_s / tau_s)


@dataclass(frozen=True)
class AutothrottleSpec:
    """Autothrottle gains and lags.

    Attributes
    ----------
    kp : proportional gain [throttle/(m/s)].
    ki : integral gain [throttle/(m/s·s)].
    filter_tau_s : airspeed measurement filter time constant [s].
    lag_tau_s : throttle (ESC/motor) first-order lag [s].
    energy_weight : weight w of the altitude error in the speed error [-]:
        ``e = (V_ref − V_f) + w (g/V_ref)(h_ref − h_f)``; 1 = total-energy hold, 0 = airspeed only.
    """

    kp: float = 0.05
    ki: float = 0.01
    filter_tau_s: float = 0.3
    lag_tau_s: float = 0.15
    energy_weight: float = 0.3


class Autothrottle:
    """PI airspeed hold with a lagged throttle (see the module docstring).

    Parameters
    ----------
    spec : gains and lags; v_ref_m_s : airspeed to hold [m/s]; throttle_trim : trim throttle
    [0–1]; dt_s : update step (the FCS period) [s].
    """

    def __init__(self, spec: AutothrottleSpec, v_ref_m_s: float, altitude_ref_m: float,
                 throttle_trim: float, dt_s: float) -> None:
        self.spec = spec
        self.v_ref_m_s = v_ref_m_s
        self.altitude_ref_m = altitude_ref_m
        self._h_f = altitude_ref_m
        self.throttle_trim = throttle_trim
        self.throttle = throttle_trim
        self._v_f = v_ref_m_s
        self._integral = 0.0
        self._dt = dt_s
        self._w_filter = _lag_weight(dt_s, spec.filter_tau_s)
        self._w_lag = _lag_weight(dt_s, spec.lag_tau_s)

    def update(self, airspeed_m_s: float, altitude_m: float) -> float:
        """One step from the measured airspeed [m/s] and altitude [m]; the throttle [0–1]."""
        s = self.spec
        self._v_f += self._w_filter * (airspeed_m_s - self._v_f)
        self._h_f += self._w_filter * (altitude_m - self._h_f)
        err = (self.v_ref_m_s - self._v_f
               + s.energy_weight * _G0 / self.v_ref_m_s * (self.altitude_ref_m - self._h_f))
        raw = self.throttle_trim + s.kp * err + s.ki * self._integral
        cmd = min(max(raw, 0.0), 1.0)
        if cmd == raw or (raw > 1.0 and err < 0.0) or (raw < 0.0 and err > 0.0):
            self._integral += err * self._dt
        self.throttle += self._w_lag * (cmd - self.throttle)
        return self.throttle


@dataclass(frozen=True)
class SafetyPilotSpec:
    """Safety-pilot (attitude/altitude hold) gains, limits and timing.

    Attributes
    ----------
    k_theta : stick per pitch-attitude error [rad/rad] (positive: nose high → push).
    k_h : pitch-attitude reference per altitude error [rad/m].
    theta_limit_rad : largest pitch-reference offset from trim [rad].
    stick_limit_rad : largest stick contribution [rad].
    lag_tau_s : first-order lag of the pilot's stick [s].
    release_s : how long after an excitation ends (or the manual stick last changed) the hold
        stays frozen [s]; cover the maneuver's recorded tail with it.
    k_v : stick per airspeed error [rad/(m/s)] (fast → pull).
    fade_tau_s : while frozen, the stick contribution decays to zero with this time constant
        [s] (0: held at its last value).
    theta_deadband_rad, h_deadband_m, v_deadband_m_s : errors the pilot ignores (≈ 2.5 σ of the
        sensor noise after the filters): at trim the stick contribution is exactly zero.
    slow_filter_tau_s : first-order filter of the airspeed and altitude it uses [s].
    """

    k_theta: float = 0.07
    k_h: float = 0.004
    theta_limit_rad: float = math.radians(5.0)
    stick_limit_rad: float = math.radians(5.0)
    lag_tau_s: float = 0.3
    release_s: float = 2.0
    k_v: float = 0.01
    fade_tau_s: float = 1.0
    theta_deadband_rad: float = math.radians(0.5)
    h_deadband_m: float = 3.0
    v_deadband_m_s: float = 0.5
    slow_filter_tau_s: float = 0.0


class SafetyPilot:
    """Slow pitch-attitude/altitude hold through the stick, frozen during maneuvers.

    Parameters
    ----------
    spec : gains and timing; theta_trim_rad : trim pitch attitude [rad]; altitude_ref_m :
    altitude to hold [m]; dt_s : update step (the FCS period) [s].
    """

    def __init__(self, spec: SafetyPilotSpec, theta_trim_rad: float, altitude_ref_m: float,
                 dt_s: float, v_ref_m_s: float = 0.0) -> None:
        self.spec = spec
        self.v_ref_m_s = v_ref_m_s
        self._w_fade = _lag_weight(dt_s, spec.fade_tau_s) if spec.fade_tau_s > 0 else 0.0
        self._w_slow = _lag_weight(dt_s, spec.slow_filter_tau_s)
        self._h_f, self._v_f = altitude_ref_m, v_ref_m_s
        self.theta_trim_rad = theta_trim_rad
        self.altitude_ref_m = altitude_ref_m
        self.stick_rad = 0.0
        self._frozen_until_s = -math.inf
        self._w_lag = _lag_weight(dt_s, spec.lag_tau_s)

    def freeze_until(self, t_s: float) -> None:
        """Hold the stick contribution constant until at least ``t_s`` [s]."""
        self._frozen_until_s = max(self._frozen_until_s, t_s)

    def frozen(self, t_s: float) -> bool:
        """True while the stick contribution is held (a maneuver or its tail) at ``t_s``."""
        return t_s < self._frozen_until_s

    def update(self, t_s: float, pitch_rad: float, altitude_m: float,
               airspeed_m_s: float = 0.0) -> float:
        """One step from the measured pitch [rad] and altitude [m]; returns the stick [rad]."""
        self._h_f += self._w_slow * (altitude_m - self._h_f)
        self._v_f += self._w_slow * (airspeed_m_s - self._v_f)
        if self.frozen(t_s):
            self.stick_rad -= self._w_fade * self.stick_rad
            return self.stick_rad
        s = self.spec
        dh = _deadband(self._h_f - self.altitude_ref_m, s.h_deadband_m)
        theta_ref = self.theta_trim_rad - _clip(s.k_h * dh, s.theta_limit_rad)
        dv = _deadband(self._v_f - self.v_ref_m_s, s.v_deadband_m_s)
        cmd = _clip(s.k_theta * _deadband(pitch_rad - theta_ref, s.theta_deadband_rad)
                    - s.k_v * dv, s.stick_limit_rad)
        self.stick_rad += self._w_lag * (cmd - self.stick_rad)
        return self.stick_rad
