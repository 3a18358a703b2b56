"""Elevator actuator: transport delay, then a first-order lag with position and rate limits.

``δ̇ = clip((clip(c, ±limit) − δ)/τ, ±rate_limit)`` where ``c`` is the FCS command delayed by
``T_d``. The state δ is integrated with the airframe (inside the RK4 step), so the airframe sees a
continuous deflection; the delayed command is piecewise constant (the FCS holds it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

__all__ = ["ActuatorSpec", "TransportDelay", "actuator_rate"]


@dataclass(frozen=True)
class ActuatorSpec:
    """First-order lag τ [s], transport delay [s], position limit [rad], rate limit [rad/s]."""

    tau_s: float = 0.020
    delay_s: float = 0.019
    limit_rad: float = 0.4363323129985824
    rate_limit_rad_s: float = 2.6179938779914944


def actuator_rate(delta_rad: float, command_rad: float, spec: ActuatorSpec) -> float:
    """Deflection rate [rad/s] of the lag towards the (position-limited) command."""
    lim = spec.limit_rad
    c = lim if command_rad > lim else (-lim if command_rad < -lim else command_rad)
    rate = (c - delta_rad) / spec.tau_s
    rl = spec.rate_limit_rad_s
    return rl if rate > rl else (-rl if rate < -rl else rate)


class TransportDelay:
    """A pure delay of piecewise-constant commands.

    ``push(t, value)`` records a command issued at time ``t`` [s]; it takes effect at
    ``t + delay_s``. ``next_change_s`` is the time of the next pending change (or ``inf``).
    """

    def __init__(self, delay_s: float, initial: float) -> None:
        self.delay_s = delay_s
        self.output = initial
        self._queue: deque[tuple[float, float]] = deque()

    def push(self, t_s: float, value: float) -> None:
        """Queue ``value`` issued at ``t_s`` (times must not decrease)."""
        self._queue.append((t_s + self.delay_s, value))

    @property
    def next_change_s(self) -> float:
        """When the next queued command becomes the output [s] (``inf`` if none)."""
        return self._queue[0][0] if self._queue else float("inf")

    def update(self, t_s: float, tol_s: float = 1e-9) -> float:
        """Release every command due by ``t_s``; return the current output."""
        q = self._queue
        while q and q[0][0] <= t_s + tol_s:
            self.output = q.popleft()[1]
        return self.output
