"""Equivalent-system matching (MIL-STD-1797A practice) of frequency responses, estimator-free.

A low-order equivalent system (LOES) with a free delay is fitted to one or more frequency
responses G_r(jω) at once, minimising the classic mismatch cost

    J = Σ_r Σ_ω [ (20 log₁₀|G_r/Ĝ_r|)² + 0.01745 (∠G_r − ∠Ĝ_r [deg])² ],

reported per frequency point (J / number of frequencies, summed over the responses). The
responses share one model: here one short-period denominator and one delay.

Models (each a small frozen dataclass with ``parameter_names``, ``responses`` and ``metrics``):

- :class:`ShortPeriodLoes`: states [α, q], ẋ = A x + B η(t − τ),
  θ = [L_α, L_q, L_η, M_α, M_q, M_η], A = [[L_α, L_q], [M_α, M_q]], B = [L_η, M_η];
  responses ``alpha`` [rad/rad], ``q`` [(rad/s)/rad] and ``az`` [g/rad], the body-z specific
  force (down positive, ≈ −1 g level) from the small-perturbation kinematics
  α̇ − q = (g/V₀) Δa_z [a_z in g], i.e. â_z/η = (V₀/g)(s α̂/η − q̂/η). ζ, ωn from det/trace of A.
- :class:`SecondOrderCommand`: y/y_cmd = K ωn² e^{−τs}/(s² + 2ζωn s + ωn²), for command
  responses of other loops (e.g. pitch attitude θ/θ_cmd of an ArduPlane- or PX4-style loop).

Pure numerics (numpy/scipy); nothing here comes from groundtune's identifier.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from groundtune.errors import ScenarioError

__all__ = ["EquivalentModel", "ShortPeriodLoes", "SecondOrderCommand", "EquivalentSystemMatch",
           "match_frequency_response", "log_grid", "mismatch_residuals", "PHASE_WEIGHT",
           "DEFAULT_POINTS", "G0_M_S2", "short_period_metrics"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

PHASE_WEIGHT = 0.01745
"""Weight of the squared phase error [deg²] against the squared gain error [dB²]."""
DEFAULT_POINTS = 40
"""Points of the fixed logarithmic grid over the band."""
G0_M_S2 = 9.80665
"""Standard gravity [m/s²] (a_z in g)."""


def log_grid(band_hz: tuple[float, float], n_points: int = DEFAULT_POINTS) -> FloatArray:
    """The fixed log-spaced grid over ``band_hz`` [Hz], as angular frequencies [rad/s]."""
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ScenarioError(f"band must be 0 < f_min < f_max [Hz], got {band_hz!r}")
    if n_points < 4:
        raise ScenarioError(f"the grid needs at least 4 points, got {n_points!r}")
    return np.asarray(2.0 * math.pi * np.geomspace(lo, hi, n_points), dtype=np.float64)


class EquivalentModel(Protocol):
    """A low-order equivalent system: parameters in, responses and metrics out."""

    @property
    def name(self) -> str:
        """Short name of the structure."""
        ...

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameter vector (the delay ``tau_s`` among them)."""
        ...

    @property
    def metric_names(self) -> tuple[str, ...]:
        """Names of the metrics :meth:`metrics` returns."""
        ...

    def responses(self, params: FloatArray, s: ComplexArray) -> dict[str, ComplexArray]:
        """Every response the model defines at the Laplace points ``s``."""
        ...

    def metrics(self, params: FloatArray) -> tuple[float, ...]:
        """The metrics of the parameter vector (NaN where undefined)."""
        ...


def short_period_metrics(a: FloatArray) -> tuple[float, float]:
    """(ζ, ωn [rad/s]) of a 2x2 matrix from det and trace (NaN when det ≤ 0)."""
    det, tr = float(np.linalg.det(a)), float(np.trace(a))
    if not det > 0.0:
        return math.nan, math.nan
    wn = math.sqrt(det)
    return -tr / (2.0 * wn), wn


@dataclass(frozen=True)
class ShortPeriodLoes:
    """The 2-state short-period LOES with delay; ``v0_m_s`` scales the a_z response."""

    v0_m_s: float
    name: str = "short_period_loes"
    parameter_names: tuple[str, ...] = ("L_alpha", "L_q", "L_eta", "M_alpha", "M_q", "M_eta",
                                        "tau_s")
    metric_names: tuple[str, ...] = ("zeta", "omega_n_rad_s")

    def responses(self, params: FloatArray, s: ComplexArray) -> dict[str, ComplexArray]:
        """α/η [rad/rad], q/η [(rad/s)/rad] and a_z/η [g/rad] at ``s``."""
        la, lq, le, ma, mq, me, tau = (float(v) for v in params)
        den = s * s - (la + mq) * s + (la * mq - lq * ma)
        delay = np.exp(-s * tau)
        alpha = (le * s + (lq * me - mq * le)) / den * delay
        q = (me * s + (ma * le - la * me)) / den * delay
        az = (self.v0_m_s / G0_M_S2) * (s * alpha - q)
        return {"alpha": alpha, "q": q, "az": az}

    def metrics(self, params: FloatArray) -> tuple[float, ...]:
        """(ζ, ωn) of A(θ)."""
        return short_period_metrics(self.a_matrix(params))

    @staticmethod
    def a_matrix(params: FloatArray) -> FloatArray:
        """A = [[L_α, L_q], [M_α, M_q]]."""
        return np.array([[params[0], params[1]], [params[3], params[4]]], dtype=np.float64)


@dataclass(frozen=True)
class SecondOrderCommand:
    """y/y_cmd = K ωn² e^{−τs} / (s² + 2ζωn s + ωn²) for the response ``response``."""

    response: str = "theta"
    name: str = "second_order_command"
    parameter_names: tuple[str, ...] = ("gain", "zeta", "omega_n_rad_s", "tau_s")
    metric_names: tuple[str, ...] = ("zeta", "omega_n_rad_s")

    def responses(self, params: FloatArray, s: ComplexArray) -> dict[str, ComplexArray]:
        """The one command response at ``s``."""
        k, zeta, wn, tau = (float(v) for v in params)
        g = k * wn * wn * np.exp(-s * tau) / (s * s + 2.0 * zeta * wn * s + wn * wn)
        return {self.response: g}

    def metrics(self, params: FloatArray) -> tuple[float, ...]:
        """(ζ, ωn)."""
        return float(params[1]), abs(float(params[2]))


@dataclass(frozen=True)
class EquivalentSystemMatch:
    """The matched equivalent system.

    Attributes
    ----------
    model : the structure's name.
    responses : the responses matched jointly (e.g. ``("q", "az")``).
    parameter_names, parameters : the matched parameter vector (delay included).
    metric_names, metrics : e.g. (ζ, ωn [rad/s]).
    cost : mismatch cost per frequency point, summed over the responses.
    cost_by_response : (response, its cost per frequency point).
    omega_rad_s : the frequencies matched [rad/s].
    method : where the frequency responses came from (e.g. ``"linearized loop"``).
    band_hz : the band of the grid [Hz].
    """

    model: str
    responses: tuple[str, ...]
    parameter_names: tuple[str, ...]
    parameters: tuple[float, ...]
    metric_names: tuple[str, ...]
    metrics: tuple[float, ...]
    cost: float
    cost_by_response: tuple[tuple[str, float], ...]
    omega_rad_s: tuple[float, ...]
    method: str = ""
    band_hz: tuple[float, float] = (math.nan, math.nan)

    @property
    def zeta(self) -> float:
        """Damping ratio of the match."""
        return self.metric("zeta")

    @property
    def omega_n(self) -> float:
        """Natural frequency of the match [rad/s]."""
        return self.metric("omega_n_rad_s")

    @property
    def tau_s(self) -> float:
        """The matched equivalent delay [s]."""
        return self.parameters[self.parameter_names.index("tau_s")]

    @property
    def theta(self) -> tuple[float, ...]:
        """The parameters without the delay."""
        i = self.parameter_names.index("tau_s")
        return self.parameters[:i] + self.parameters[i + 1:]

    def metric(self, name: str) -> float:
        """One metric by name."""
        if name not in self.metric_names:
            raise KeyError(f"unknown metric {name!r}; valid: {', '.join(self.metric_names)}")
        return self.metrics[self.metric_names.index(name)]


def mismatch_residuals(measured: ComplexArray, model: ComplexArray) -> FloatArray:
    """Per point [20 log₁₀|G/Ĝ| ..., √0.01745 ∠(G/Ĝ) [deg] ...] (squares sum to the cost)."""
    ratio = measured / model
    return np.concatenate([20.0 * np.log10(np.abs(ratio)),
                           math.sqrt(PHASE_WEIGHT) * np.degrees(np.angle(ratio))])


def match_frequency_response(omega_rad_s: FloatArray, measured: Mapping[str, ComplexArray],
                             model: EquivalentModel, starts: Sequence[Sequence[float]], *,
                             method: str = "", band_hz: tuple[float, float] | None = None
                             ) -> EquivalentSystemMatch:
    """Fit ``model`` to the responses in ``measured`` jointly (best of the ``starts``).

    Parameters
    ----------
    omega_rad_s : (M,) frequencies [rad/s] of every measured response.
    measured : response name → (M,) complex frequency response; names must be among the
        model's responses.
    model : the equivalent-system structure.
    starts : initial parameter vectors (the one with the lowest final cost wins).
    method, band_hz : recorded in the result.
    """
    omega = np.asarray(omega_rad_s, dtype=np.float64)
    s: ComplexArray = (1j * omega).astype(np.complex128)
    names = tuple(measured)
    data = {r: np.asarray(measured[r], dtype=np.complex128) for r in names}
    _check_inputs(omega, data, model, s, starts)

    def resid(p: FloatArray) -> FloatArray:
        hat = model.responses(p, s)
        out = np.concatenate([mismatch_residuals(data[r], hat[r]) for r in names])
        return np.where(np.isfinite(out), out, 1e6)

    best = None
    for x0 in starts:
        sol = least_squares(resid, np.asarray(x0, dtype=np.float64), x_scale="jac",
                            max_nfev=4000, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    p = best.x
    hat = model.responses(p, s)
    by_resp = tuple((r, float(np.sum(mismatch_residuals(data[r], hat[r]) ** 2) / omega.size))
                    for r in names)
    band = band_hz if band_hz is not None else (omega[0] / (2 * math.pi),
                                                omega[-1] / (2 * math.pi))
    return EquivalentSystemMatch(
        model.name, names, tuple(model.parameter_names), tuple(float(v) for v in p),
        tuple(model.metric_names), tuple(float(v) for v in model.metrics(p)),
        float(sum(c for _, c in by_resp)), by_resp, tuple(float(w) for w in omega), method,
        (float(band[0]), float(band[1])))


def _check_inputs(omega: FloatArray, data: Mapping[str, ComplexArray], model: EquivalentModel,
                  s: ComplexArray, starts: Sequence[Sequence[float]]) -> None:
    if omega.ndim != 1 or omega.size < 4 or not np.all(np.isfinite(omega)) or np.any(omega <= 0):
        raise ScenarioError(f"need >= 4 positive finite frequencies, got {omega!r}")
    if not data:
        raise ScenarioError("no frequency response to match")
    if not starts:
        raise ScenarioError("need at least one start for the match")
    for x0 in starts:
        if len(x0) != len(model.parameter_names):
            raise ScenarioError(f"a start needs {len(model.parameter_names)} values "
                                f"({', '.join(model.parameter_names)}), got {len(x0)}")
    known = model.responses(np.asarray(starts[0], dtype=np.float64), s[:1])
    for name, g in data.items():
        if name not in known:
            raise ScenarioError(f"model {model.name!r} has no response {name!r}; valid: "
                                + ", ".join(known))
        if g.shape != omega.shape or not np.all(np.isfinite(g)) or np.any(g == 0):
            raise ScenarioError(f"response {name!r} must be {omega.size} finite nonzero values")
