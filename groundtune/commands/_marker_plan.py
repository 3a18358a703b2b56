"""How ``replay`` without a journal cuts a maneuver window found by the onboard excitation marker.

A sign pair (``IdentifyOptions.sign_pair_s``) and a pre-rolled period (``period_s``) are cut at
the excitation's start in the record. With the journal, the session's windows start the
scenario's ``lead_s`` before it; a window found by the marker starts the detection's lead before
it (:data:`MARKER_LEAD_S`), and the cuts must count from there (with the scenario's 1.5 s they
fell 0.5 s late). A scenario with ``sign_pair_from > 1`` flies its first maneuvers as one signal
(pre-rolled when ``preroll_s > 0``) and the rest as pairs: which one a window flew is told by the
length of its marker run.
"""

from __future__ import annotations

from dataclasses import replace

from groundtune.core.identify import IdentifyOptions
from groundtune.core.maneuvers import Window
from groundtune.protocol.session_commands import ExcitationPlan

__all__ = ["MARKER_LEAD_S", "MARKER_TAIL_S", "marker_window_options"]

MARKER_LEAD_S = 1.0  # the record kept before a marker run (find_windows' default)
MARKER_TAIL_S = 1.5  # ... and after it


def marker_window_options(options: IdentifyOptions, plan: ExcitationPlan,
                          window: Window) -> IdentifyOptions:
    """``options`` with the cuts of the plan ``window`` flew (a window the marker found, padded
    by :data:`MARKER_LEAD_S` and :data:`MARKER_TAIL_S`): one signal, as maneuver 1 flies it, or
    ``plan`` itself (a pair from ``sign_pair_from`` on), whichever plays for the length closest
    to the marker run's."""
    run_s = window.duration_s - MARKER_LEAD_S - MARKER_TAIL_S
    flown = min((plan.for_maneuver(0), plan),
                key=lambda p: abs(p.window_s - p.lead_s - p.tail_s - run_s))
    flown = replace(flown, lead_s=MARKER_LEAD_S, tail_s=MARKER_TAIL_S)
    return replace(options, sign_pair_s=flown.sign_pair_s, period_s=flown.period_s,
                   excited_hz=flown.period_lines_hz or options.excited_hz)
