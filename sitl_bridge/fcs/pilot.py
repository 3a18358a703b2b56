"""Scripted pilot: a held stick plus an optional excitation signal played from a start time.

The excitation is any sampled signal (e.g. from ``groundtune.core.excitation.generate``; times
strictly increasing, not necessarily uniform), interpolated linearly in time and zero outside its
span.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

__all__ = ["ScriptedPilot"]


class ScriptedPilot:
    """Stick η(t) [rad, as elevator command] = held value + playing excitation."""

    def __init__(self) -> None:
        self.held_rad = 0.0
        self._start_s = 0.0
        self._t: list[float] = []
        self._u: list[float] = []
        self._end_s = -1.0

    def start(self, t_now_s: float, t_s: Sequence[float], u_rad: Sequence[float]) -> None:
        """Play the signal ``u_rad(t_s)`` so that ``t_s[0]`` falls at ``t_now_s`` [s]."""
        if len(t_s) < 2 or len(t_s) != len(u_rad):
            raise ValueError(f"an excitation needs >= 2 samples with matching time, got "
                             f"{len(t_s)} times and {len(u_rad)} values")
        t = [float(v) - float(t_s[0]) for v in t_s]
        if any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ValueError("excitation times must be strictly increasing")
        self._t = t
        self._start_s = t_now_s
        self._u = [float(v) for v in u_rad]
        self._end_s = t_now_s + t[-1]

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
        x = t_s - self._start_s
        t = self._t
        if x < -1e-12 or x > t[-1] + 1e-12:
            return self.held_rad
        i = min(max(bisect.bisect_right(t, x) - 1, 0), len(t) - 2)
        w = (x - t[i]) / (t[i + 1] - t[i])
        return self.held_rad + (1.0 - w) * self._u[i] + w * self._u[i + 1]
