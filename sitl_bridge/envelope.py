"""The flight envelope of the SITL airframe and the error raised when the state leaves it.

The model holds only inside its envelope: air from ahead (|α| ≤ 90°) at more than
:data:`MIN_AIRSPEED_FRACTION` of the trim airspeed, every state finite. :func:`departure_reason`
says why a state is outside (pure, no simulation needed); :class:`VehicleDeparted` is what
:meth:`sitl_bridge.sim.Simulation.advance` raises then. Both are importable from
:mod:`sitl_bridge.sim` too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from groundtune.errors import GroundtuneError

__all__ = ["VehicleDeparted", "departure_reason", "ALPHA_ENVELOPE_RAD", "MIN_AIRSPEED_FRACTION"]

ALPHA_ENVELOPE_RAD = (math.radians(-90.0), math.radians(90.0))
"""Air-relative α [rad] outside which the airframe has departed: air from behind (a tumble or
tail slide). The tables span −15°…40° and are read at their edge beyond; in reversed flow the
stability-axis transform turns roll damping into roll propulsion and the state overflows."""
MIN_AIRSPEED_FRACTION = 0.2
"""Air-relative speed below this fraction of the trim airspeed is a departure (tail slide)."""


class VehicleDeparted(GroundtuneError):
    """The simulated airframe left its flight envelope (tumble, deep stall, non-finite state).

    Physics, not a software fault: usually gains that destabilise the aircraft at large
    amplitude. The simulation refuses to advance further.

    Attributes
    ----------
    time_s : vehicle time of the detection [s].
    state : the 13 states (12 airframe states, then the elevator [rad]) at that time.
    gains : SAS gains in effect (k_alpha [rad/rad], k_q [s]).
    reason : which limit was crossed, with the value.
    """

    def __init__(self, time_s: float, state: tuple[float, ...], gains: tuple[float, float],
                 reason: str) -> None:
        self.time_s, self.state, self.gains, self.reason = time_s, state, gains, reason
        super().__init__(f"vehicle departed at t = {time_s:.3f} s: {reason} (gains k_alpha = "
                         f"{gains[0]:.4g}, k_q = {gains[1]:.4g}; state u, v, w, p, q, r = "
                         f"{', '.join(f'{v:.3g}' for v in state[:6])})")


def departure_reason(x: Sequence[float], gust: Sequence[float], v_trim_m_s: float) -> str | None:
    """Why the state ``x`` is outside the flight envelope, or None when it is inside.

    Parameters
    ----------
    x : plant state (u, v, w [m/s] first; see :data:`sitl_bridge.model.plant.STATE_NAMES`).
    gust : wind in body axes (u, v, w [m/s], then rates) the airframe flies through.
    v_trim_m_s : the trim airspeed [m/s] (the speed limit is a fraction of it).
    """
    if not all(math.isfinite(v) for v in x):
        return "non-finite state"
    ua, va, wa = x[0] - gust[0], x[1] - gust[1], x[2] - gust[2]
    speed = math.sqrt(ua * ua + va * va + wa * wa)
    if speed < MIN_AIRSPEED_FRACTION * v_trim_m_s:
        return (f"airspeed {speed:.2f} m/s below {MIN_AIRSPEED_FRACTION:g} x trim "
                f"({MIN_AIRSPEED_FRACTION * v_trim_m_s:.2f} m/s)")
    alpha = math.atan2(wa, ua)
    lo, hi = ALPHA_ENVELOPE_RAD
    if not lo <= alpha <= hi:
        return (f"angle of attack {math.degrees(alpha):.1f} deg outside "
                f"[{math.degrees(lo):g}, {math.degrees(hi):g}] deg")
    return None
