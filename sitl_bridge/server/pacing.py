"""The simulated clock waits for its reader: pacing by the ground station's read reports.

A real vehicle flies on whether or not anybody reads its telemetry. The SITL is a simulator: when
it runs faster than real time beside a ground station that the machine cannot schedule often
enough, the station's UDP receive buffer overflows and the telemetry has holes no real link would
have made (a 2-s gap refuses the maneuver). With ``serve --wait-for-reader LEAD_S`` (the built-in
SITL of ``groundtune tune`` passes it; nothing else does) the SITL holds its vehicle time while it
is more than ``LEAD_S`` vehicle seconds ahead of what the ground station reports having read.

Read report (ground station -> SITL): NAMED_VALUE_INT name :data:`READ_REPORT_NAME`,
``time_boot_ms`` = the newest vehicle boot time [ms] the station has taken off its socket (value
unused, 0). Until the first report, and again when none came for :data:`RELEASE_S` wall seconds
(the reader is gone), the clock runs free, as without the option. While held, heartbeats (at
least once a wall second) and the parameter and command protocols go on.
"""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["READ_REPORT_NAME", "RELEASE_S", "ReaderPace"]

READ_REPORT_NAME = "GT_READ"
RELEASE_S = 30.0  # wall seconds without a read report after which the clock runs free again


def _name(msg: Any) -> str:
    raw = msg.name
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.rstrip("\x00")


class ReaderPace:
    """How far the vehicle clock may run ahead of the ground station's read reports.

    Parameters
    ----------
    lead_s : vehicle seconds the clock may be ahead of the newest read report.
    """

    def __init__(self, lead_s: float) -> None:
        if not lead_s > 0:
            raise ValueError(f"the reader's lead must be > 0 s, got {lead_s!r}")
        self.lead_us = int(round(lead_s * 1e6))
        self.read_us: int | None = None
        self.reports = 0
        self.held_s = 0.0  # wall seconds the clock was held so far
        self._heard = -math.inf
        self._held_since: float | None = None

    def note(self, msg: Any) -> bool:
        """Take one incoming message; True if it was a read report."""
        if msg.get_type() != "NAMED_VALUE_INT" or _name(msg) != READ_REPORT_NAME:
            return False
        read_us = int(msg.time_boot_ms) * 1000
        self.read_us = read_us if self.read_us is None else max(self.read_us, read_us)
        self._heard = time.monotonic()
        self.reports += 1
        return True

    def limit_us(self) -> int | None:
        """The vehicle time [µs] the clock may reach now (None: no limit)."""
        if self.read_us is None or time.monotonic() - self._heard > RELEASE_S:
            return None
        return self.read_us + self.lead_us

    def held(self, vt_us: int) -> bool:
        """True when the clock at ``vt_us`` may not advance; accounts the time held."""
        limit = self.limit_us()
        now = time.monotonic()
        holding = limit is not None and vt_us >= limit
        if holding and self._held_since is None:
            self._held_since = now
        elif not holding and self._held_since is not None:
            self.held_s += now - self._held_since
            self._held_since = None
        return holding
