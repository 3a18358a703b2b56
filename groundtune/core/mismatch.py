"""The warning a session gives when the LOES does not describe the maneuver's response.

The frequency-response match reports its mismatch cost per point, summed over the matched
channels (:attr:`.identify_base.Identification.match_cost`, the truth's measure). MIL-STD-1797A
calls an equivalent-system match good below ``J = 10`` with ``J = (20 / n) sum [dB^2 +
0.01745 deg^2]`` per response, i.e. 0.5 per point per response; over q and a_z that is 1.0,
:data:`MISMATCH_WARN_COST`. Measured noise-free on the SITL (``python bench/invariance.py``):
0.03-0.7 for every maneuver inside the linear range (the sign pair at 1 deg included), 1.1-1.6
for a single 1-deg record at the paper scenario's final gains (whose zeta is then 7 % off), 2.9
(pair) and 9.1 (single) at 2 deg there, where the truth's match of the nonlinear loop reaches
4.2 (0.45 at 1 deg).
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["MISMATCH_WARN_COST", "mismatch_warning"]

MISMATCH_WARN_COST = 1.0  # per point, summed over q and a_z (module docstring)


class _Matched(Protocol):
    @property
    def match_cost(self) -> float | None: ...


def mismatch_warning(idn: _Matched, limit: float = MISMATCH_WARN_COST) -> str | None:
    """The warning for a match cost above ``limit`` (None: no cost, or within it). Any
    identification with a ``match_cost`` (the attitude equivalent system reports None)."""
    cost = idn.match_cost
    if cost is None or not cost > limit:
        return None
    return (f"warning: LOES mismatch cost {cost:.3g} per point exceeds {limit:g}: the response "
            "is not that of a linear short period over the band (nonlinear at this amplitude, "
            "or disturbed); the metrics of this maneuver are biased: fly a smaller amplitude")
