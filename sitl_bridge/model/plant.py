"""The plant interface: what the simulator needs from an airframe.

Any airframe that implements :class:`Plant` can be flown by ``sitl_bridge.sim.Simulation``
with the same FCS, actuators, sensors and server. State and input vectors are plain sequences of
floats (fast in the integration loop); their meaning is given by ``state_names`` and
``input_names``. The simulator relies on these state names: ``u, v, w`` [m/s body],
``p, q, r`` [rad/s], ``phi, theta, psi`` [rad], ``north, east`` [m], ``h`` [m, up], and on the
inputs ``elevator, aileron, rudder`` [rad], ``throttle`` [0–1].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = ["Plant", "TrimResult", "AirframeOutputs", "STATE_NAMES", "INPUT_NAMES"]

STATE_NAMES: tuple[str, ...] = ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi",
                                "north", "east", "h")
INPUT_NAMES: tuple[str, ...] = ("elevator", "aileron", "rudder", "throttle")
NO_GUST: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TrimResult:
    """A straight-and-level trim.

    Attributes
    ----------
    airspeed_m_s, altitude_m : the flight condition.
    alpha_rad : trim angle of attack (= pitch attitude) [rad].
    delta_trim_rad : trim elevator [rad] (positive TE down).
    throttle : trim throttle [0–1]; thrust_n : trim thrust [N].
    state : trimmed state vector (``Plant.state_names``); inputs : trimmed input vector.
    residual : max |state derivative| of u̇, ẇ, q̇ at the solution.
    """

    airspeed_m_s: float
    altitude_m: float
    alpha_rad: float
    delta_trim_rad: float
    throttle: float
    thrust_n: float
    state: tuple[float, ...]
    inputs: tuple[float, ...]
    residual: float


@dataclass(frozen=True)
class AirframeOutputs:
    """Instantaneous true outputs of the airframe (what ideal sensors would read).

    Angles [rad], rates [rad/s], specific forces [g] in body axes (z down; ≈ −1 g level).
    """

    alpha_rad: float
    beta_rad: float
    airspeed_m_s: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    ax_g: float
    ay_g: float
    az_g: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    altitude_m: float


@runtime_checkable
class Plant(Protocol):
    """An airframe the simulator can fly."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]

    def derivatives(self, x: Sequence[float], u: Sequence[float],
                    gust: Sequence[float] = NO_GUST) -> list[float]:
        """State derivative for state ``x``, inputs ``u`` and body-axis gust
        ``(u_g, v_g, w_g [m/s], p_g, q_g, r_g [rad/s])``."""
        ...

    def outputs(self, x: Sequence[float], u: Sequence[float],
                gust: Sequence[float] = NO_GUST) -> AirframeOutputs:
        """True outputs at ``x``, ``u``."""
        ...

    def trim(self, airspeed_m_s: float, altitude_m: float) -> TrimResult:
        """Straight-and-level trim at a true airspeed [m/s] and altitude [m]."""
        ...
