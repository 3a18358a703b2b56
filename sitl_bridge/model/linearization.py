"""Numerical linearization of a plant about a trim, and its modes.

Central differences of ``Plant.derivatives`` with per-variable steps. The longitudinal
``(u, w, q, theta)`` and lateral ``(v, p, r, phi)`` blocks are taken from the full A matrix
(they decouple at a symmetric trim).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from sitl_bridge.model.plant import Plant, TrimResult

__all__ = ["LinearModel", "Mode", "AirframeModes", "linearize", "airframe_modes",
           "mode_of_pair", "LONGITUDINAL_STATES", "LATERAL_STATES"]

FloatArray = NDArray[np.float64]
LONGITUDINAL_STATES = ("u", "w", "q", "theta")
LATERAL_STATES = ("v", "p", "r", "phi")
_STEP = {"u": 1e-3, "v": 1e-3, "w": 1e-3, "p": 1e-4, "q": 1e-4, "r": 1e-4, "phi": 1e-5,
         "theta": 1e-5, "psi": 1e-5, "north": 1e-2, "east": 1e-2, "h": 1e-2,
         "elevator": 1e-5, "aileron": 1e-5, "rudder": 1e-5, "throttle": 1e-4}


@dataclass(frozen=True)
class LinearModel:
    """ẋ = A x + B u about a trim, with the names of states and inputs."""

    a: FloatArray
    b: FloatArray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]

    def block(self, states: tuple[str, ...], inputs: tuple[str, ...] = ()
              ) -> tuple[FloatArray, FloatArray]:
        """Sub-matrices (A_ss, B_si) for the named states and inputs."""
        i = [self.state_names.index(s) for s in states]
        j = [self.input_names.index(s) for s in inputs]
        return self.a[np.ix_(i, i)], self.b[np.ix_(i, j)]


@dataclass(frozen=True)
class Mode:
    """One mode: natural frequency [rad/s], damping ratio, time constant [s] (real modes),
    and the eigenvalue(s)."""

    omega_n: float
    zeta: float
    time_constant_s: float
    eigenvalues: tuple[complex, ...]


@dataclass(frozen=True)
class AirframeModes:
    """Bare-airframe modes at a trim."""

    short_period: Mode
    phugoid: Mode
    dutch_roll: Mode
    roll: Mode
    spiral: Mode


def linearize(plant: Plant, trim: TrimResult) -> LinearModel:
    """Central-difference Jacobians of ``plant.derivatives`` at ``trim``."""
    x0 = list(trim.state)
    u0 = list(trim.inputs)
    a = np.zeros((len(x0), len(x0)))
    b = np.zeros((len(x0), len(u0)))
    for j, name in enumerate(plant.state_names):
        h = _STEP.get(name, 1e-5)
        xp, xm = list(x0), list(x0)
        xp[j] += h
        xm[j] -= h
        a[:, j] = (np.subtract(plant.derivatives(xp, u0), plant.derivatives(xm, u0))) / (2 * h)
    for j, name in enumerate(plant.input_names):
        h = _STEP.get(name, 1e-5)
        up, um = list(u0), list(u0)
        up[j] += h
        um[j] -= h
        b[:, j] = (np.subtract(plant.derivatives(x0, up), plant.derivatives(x0, um))) / (2 * h)
    return LinearModel(a, b, tuple(plant.state_names), tuple(plant.input_names))


def mode_of_pair(eigs: tuple[complex, ...]) -> Mode:
    """Mode of an oscillatory pair or a single real eigenvalue."""
    lam = eigs[0]
    wn = abs(lam)
    zeta = -lam.real / wn if wn > 0 else math.nan
    tc = -1.0 / lam.real if lam.real != 0 else math.inf
    return Mode(float(wn), float(zeta), float(tc), eigs)


def airframe_modes(model: LinearModel) -> AirframeModes:
    """Short period, phugoid, Dutch roll, roll and spiral modes of a linear model."""
    lon = np.linalg.eigvals(model.block(LONGITUDINAL_STATES)[0])
    lat = np.linalg.eigvals(model.block(LATERAL_STATES)[0])
    lon_pairs = sorted((e for e in lon if e.imag > 0), key=abs)
    if len(lon_pairs) != 2:
        raise ArithmeticError(f"expected two oscillatory longitudinal modes, got eigenvalues {lon}")
    lat_osc = [e for e in lat if e.imag > 0]
    lat_real = sorted((e for e in lat if e.imag == 0), key=abs)
    if len(lat_osc) != 1 or len(lat_real) != 2:
        raise ArithmeticError(f"unexpected lateral eigenvalues {lat}")
    return AirframeModes(
        short_period=mode_of_pair((complex(lon_pairs[1]), complex(lon_pairs[1]).conjugate())),
        phugoid=mode_of_pair((complex(lon_pairs[0]), complex(lon_pairs[0]).conjugate())),
        dutch_roll=mode_of_pair((complex(lat_osc[0]), complex(lat_osc[0]).conjugate())),
        roll=mode_of_pair((complex(lat_real[1]),)),
        spiral=mode_of_pair((complex(lat_real[0]),)),
    )
