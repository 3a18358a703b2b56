"""The last guard before any PARAM_SET of a tuning session (and of ``groundtune params apply``).

Only the scenario's gains are ever written, each within its bounds; a restore writes exactly the
pre-session value.
"""

from __future__ import annotations

import math

from groundtune.protocol import session as ses
from groundtune.session.scenario import Scenario

__all__ = ["write_refusal"]


def write_refusal(cmd: ses.WriteGains | ses.RevertGains, scenario: Scenario,
                  backup: ses.Gains) -> tuple[str, str] | None:
    """The last guard before any PARAM_SET: (name, reason) of the first value refused, or None.

    Whatever the optimiser or the session asks, only the scenario's gains are written: a
    :class:`~groundtune.protocol.session.WriteGains` value must be finite and within the
    scenario's ``[min, max]`` of that gain; a :class:`~groundtune.protocol.session.RevertGains`
    value must be exactly the pre-session value in ``backup`` (the session's backup).
    """
    limits = scenario.safety_limits()
    bounds = dict(zip(limits.gain_names, zip(limits.lower, limits.upper, strict=True),
                      strict=True))
    saved = dict(backup)
    for name, value in cmd.values:
        if name not in bounds:
            return name, (f"parameter {name!r} is not a gain of scenario {scenario.name!r} "
                          f"(valid: {', '.join(bounds)})")
        lo, hi = bounds[name]
        if isinstance(cmd, ses.RevertGains):
            if name not in saved or not value == saved[name]:
                return name, (f"restore of {name} = {value!r} is not the pre-session value "
                              f"{saved.get(name)!r}")
        elif not (math.isfinite(value) and lo <= value <= hi):
            return name, f"{name} = {value!r} outside the scenario bounds [{lo:g}, {hi:g}]"
    return None

