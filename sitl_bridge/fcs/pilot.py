"""Scripted pilot: a held stick plus an optional excitation signal played from a start time.

The excitation is any uniformly sampled signal (e.g. from ``groundtune.core.excitation.generate``)
and is interpolated linearly in time; it is zero outside its span.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["ScriptedPilot"]


class ScriptedPilot:
    """Stick η(t) [rad, as elevator command] = held value + playing excitation."""

    def __init__(self) -> None:
        self.held_rad = 0.0
        self._start_s = 0.0
        self._dt_s = 1.0
        self._u: list[float] = []
        self._end_s = -1.0

    def start(self, t_now_s: float, t_s: Sequence[float], u_rad: Sequence[float]) -> None:
        """Play the uniformly sampled signal ``u_rad(t_s)`` starting at ``t_now_s`` [s]."""
        if len(t_s) < 2 or len(t_s) != len(u_rad):
            raise ValueError(f"an excitation needs >= 2 samples with matching time, got "
                             f"{len(t_s)} times and {len(u_rad)} values")
        self._dt_s = (float(t_s[-1]) - float(t_s[0])) / (len(t_s) - 1)
        self._start_s = t_now_s - float(t_s[0])
        self._u = [float(v) for v in u_rad]
        self._end_s = self._start_s + float(t_s[-1])

    def stop(self) -> None:
        """Abort the excitation."""
        self._u = []
        self._end_s = -1.0

    def active(self, t_s: float) -> bool:
        """True while an excitation is playing at ``t_s``."""
        return bool(self._u) and t_s <= self._end_s + 1e-12

    def stick(self, t_s: float) -> float:
        """Stick at time ``t_s`` [rad]."""
        if not self._u:
            return self.held_rad
        f = (t_s - self._start_s) / self._dt_s
        n = len(self._u)
        if f < 0.0 or f > n - 1 + 1e-9:
            return self.held_rad
        i = min(int(f), n - 2)
        w = f - i
        return self.held_rad + (1.0 - w) * self._u[i] + w * self._u[i + 1]
