"""Discrete linear models of the autopilot pitch loops (for the linear truth).

Each loop is affine in its memory and inputs while nothing saturates (limits, clamps, the
integrator limit), so its small-signal model x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k]
is obtained exactly by probing one controller update with unit perturbations around zero
(:func:`probe_linear`). The models: :func:`arduplane_fbwa_model` and :func:`px4_stabilized_model`
(inputs θ_cmd [rad], θ [rad], q [rad/s]; output the normalised elevator, positive nose up).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.fcs.arduplane_pitch import (
    ArduPitchGains,
    ArduPitchInputs,
    ArduPitchState,
    ArduPlaneMode,
    arduplane_pitch_step,
)
from sitl_bridge.fcs.px4_pitch import (
    Px4Mode,
    Px4PitchGains,
    Px4PitchInputs,
    Px4PitchState,
    px4_pitch_step,
)

__all__ = ["DiscreteController", "probe_linear", "arduplane_fbwa_model", "px4_stabilized_model"]

FloatArray = NDArray[np.float64]
INPUTS = ("theta_cmd_rad", "theta_rad", "q_rad_s")


@dataclass(frozen=True)
class DiscreteController:
    """x[k+1] = A x[k] + B u[k]; y[k] = C x[k] + D u[k], sampled every ``dt_s``.

    ``y`` is the normalised elevator (positive nose up); the surrogate's linkage makes the
    elevator command δ = −y · full-scale deflection.
    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    dt_s: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]


StepFn = Callable[[FloatArray, FloatArray], tuple[float, FloatArray]]


def probe_linear(step: StepFn, n_x: int, n_u: int, eps: float = 1e-6
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(A, B, C, D) of an update ``step(x, u) -> (y, x_next)`` that is linear around zero."""
    x0, u0 = np.zeros(n_x), np.zeros(n_u)
    y0, xn0 = step(x0, u0)
    a, b = np.zeros((n_x, n_x)), np.zeros((n_x, n_u))
    c, d = np.zeros((1, n_x)), np.zeros((1, n_u))
    for j in range(n_x):
        y, xn = step(x0 + eps * np.eye(n_x)[j], u0)
        a[:, j], c[0, j] = (xn - xn0) / eps, (y - y0) / eps
    for j in range(n_u):
        y, xn = step(x0, u0 + eps * np.eye(n_u)[j])
        b[:, j], d[0, j] = (xn - xn0) / eps, (y - y0) / eps
    return a, b, c, d


def arduplane_fbwa_model(g: ArduPitchGains, eas_m_s: float, dt_s: float,
                         eas2tas: float = 1.0) -> DiscreteController:
    """The FBWA pitch loop around wings level at ``eas_m_s`` (θ_cmd is the pitch demand
    including PTCH_TRIM_DEG; the stick maps to it statically within the limits)."""
    g0 = _no_trim(g)

    def step(x: FloatArray, u: FloatArray) -> tuple[float, FloatArray]:
        st = ArduPitchState(float(x[0]), float(x[1]), float(x[2]), float(x[3]), 0.0, False)
        stick = float(np.degrees(u[0])) / g0.pitch_lim_max_deg
        out = arduplane_pitch_step(ArduPitchInputs(ArduPlaneMode.FBWA, stick, float(u[1]), 0.0,
                                                   float(u[2]), eas_m_s, eas2tas), st, g0, dt_s)
        n = out.state
        return out.elevator, np.array([n.target, n.error, n.derivative, n.integrator])

    a, b, c, d = probe_linear(step, 4, 3)
    return DiscreteController(a, b, c, d, dt_s, ("target", "error", "derivative", "integrator"),
                              INPUTS)


def _no_trim(g: ArduPitchGains) -> ArduPitchGains:
    from dataclasses import replace

    big = max(abs(g.pitch_lim_max_deg), abs(g.pitch_lim_min_deg), 1.0)
    return replace(g, pitch_trim_deg=0.0, pitch_lim_max_deg=big, pitch_lim_min_deg=-big)


def px4_stabilized_model(g: Px4PitchGains, airspeed_m_s: float, dt_s: float
                         ) -> DiscreteController:
    """The STABILIZED pitch loop around wings level at ``airspeed_m_s`` (θ_cmd is the pitch
    setpoint including FW_PSP_OFF; the trim offset is removed)."""
    from dataclasses import replace

    g0 = replace(g, trim_pitch=0.0, dtrim_p_vmin=0.0, dtrim_p_vmax=0.0, psp_off_deg=0.0,
                 man_p_max_deg=max(g.man_p_max_deg, 1.0))

    def step(x: FloatArray, u: FloatArray) -> tuple[float, FloatArray]:
        st = Px4PitchState(float(x[0]), float(x[1]), True)
        stick = -float(np.degrees(u[0])) / g0.man_p_max_deg
        out = px4_pitch_step(Px4PitchInputs(Px4Mode.STABILIZED, stick, float(u[1]), 0.0,
                                            float(u[2]), airspeed_m_s), st, g0, dt_s)
        return out.elevator, np.array([out.state.integrator, out.state.q_prev_rad_s])

    a, b, c, d = probe_linear(step, 2, 3)
    return DiscreteController(a, b, c, d, dt_s, ("integrator", "q_prev"), INPUTS)
