"""The ``--seeds`` argument of the live-session benchmarks (``bench/radio_loss.py``,
``bench/autopilot_sessions.py``): a range ``1-10`` or a list ``3,7``."""

from __future__ import annotations

__all__ = ["parse_seeds"]


def parse_seeds(text: str) -> list[int]:
    """``"1-10"`` -> 1..10 inclusive; ``"3,7"`` -> [3, 7]."""
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]
