"""The measured short-period record that every identification stage consumes.

A :class:`ShortPeriodRecord` is one maneuver's five signals on a *uniform* time grid, in SI
units (radians, rad/s, seconds) except ``az_g`` (body-z specific force in g, down positive, as an
accelerometer reads it: about -1 g in level flight). It is built by ``core.maneuvers`` from
telemetry, by the SITL from its sensors, or from a CSV file; it validates itself on creation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import DataError

__all__ = ["ShortPeriodRecord", "SIGNAL_FIELDS"]

FloatArray = NDArray[np.float64]

SIGNAL_FIELDS: tuple[str, ...] = ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad")

_UNIFORM_RTOL = 1e-3  # relative spread of time steps accepted as "uniform"


@dataclass(frozen=True)
class ShortPeriodRecord:
    """One maneuver: time and the five identification signals, sampled uniformly.

    Attributes
    ----------
    t_s : (N,) vehicle time [s], strictly increasing, uniform spacing ``dt_s``.
    alpha_rad : (N,) angle of attack [rad].
    q_rad_s : (N,) body pitch rate [rad/s].
    az_g : (N,) body-z specific force [g], down positive.
    eta_rad : (N,) pilot stick, expressed as the elevator command it asks for [rad].
    delta_rad : (N,) measured elevator deflection [rad].
    v0_m_s : trim true airspeed [m/s].
    noise_var : white-noise variances of alpha, q, a_z as they enter this grid, estimated on
        the samples at their own times before resampling (``core.maneuvers.extract``): each
        raw sigma^2 times the mean raw interval over ``dt_s`` (the in-band noise density of the
        samples that arrived). None: estimate on the grid itself (samples taken on it).
    """

    t_s: FloatArray
    alpha_rad: FloatArray
    q_rad_s: FloatArray
    az_g: FloatArray
    eta_rad: FloatArray
    delta_rad: FloatArray
    v0_m_s: float
    noise_var: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        object.__setattr__(self, "t_s", t)
        if t.ndim != 1 or t.size < 8:
            raise DataError(f"a record needs at least 8 samples on a 1-D time axis, got {t.shape}")
        for name in SIGNAL_FIELDS:
            x = np.asarray(getattr(self, name), dtype=np.float64)
            if x.shape != t.shape:
                raise DataError(f"signal {name} has shape {x.shape}, time has {t.shape}")
            if not np.all(np.isfinite(x)):
                raise DataError(f"signal {name} contains NaN or infinite values")
            object.__setattr__(self, name, x)
        if not np.all(np.isfinite(t)):
            raise DataError("time contains NaN or infinite values")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            bad = int(np.argmax(steps <= 0.0))
            raise DataError(
                f"time is not strictly increasing at sample {bad + 1} (t={float(t[bad + 1])!r})")
        dt = float(np.mean(steps))
        if np.max(np.abs(steps - dt)) > _UNIFORM_RTOL * dt:
            raise DataError(
                f"time grid is not uniform (steps from {steps.min():.6g} to {steps.max():.6g} s); "
                "resample the record first (core.maneuvers)"
            )
        if not (np.isfinite(self.v0_m_s) and self.v0_m_s > 0.0):
            raise DataError(f"trim airspeed v0_m_s must be positive, got {self.v0_m_s!r}")

    @property
    def dt_s(self) -> float:
        """Sample interval [s]."""
        return float((self.t_s[-1] - self.t_s[0]) / (self.t_s.size - 1))

    @property
    def duration_s(self) -> float:
        """Record length T = N * dt [s] (the span of the finite Fourier integral)."""
        return float(self.t_s[-1] - self.t_s[0])

    def signal(self, name: str) -> FloatArray:
        """One of :data:`SIGNAL_FIELDS` by name."""
        if name not in SIGNAL_FIELDS:
            raise DataError(f"unknown signal {name!r}; valid: {', '.join(SIGNAL_FIELDS)}")
        value: FloatArray = getattr(self, name)
        return value

    def cut(self, i0: int, n: int) -> ShortPeriodRecord:
        """Samples ``i0 .. i0 + n - 1`` as a record of their own (the trim airspeed and the
        noise estimate kept): a sign pair's windows, a pre-rolled period."""
        keep = slice(i0, i0 + n)
        return replace(self, t_s=self.t_s[keep], alpha_rad=self.alpha_rad[keep],
                       q_rad_s=self.q_rad_s[keep], az_g=self.az_g[keep],
                       eta_rad=self.eta_rad[keep], delta_rad=self.delta_rad[keep])
