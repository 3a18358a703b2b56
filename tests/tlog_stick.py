"""Reading a session's flight.tlog for the stick the vehicle reported (shared by e2e tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pymavlink import mavutil


def stick_and_texts(tlog: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Vehicle time [s] and ``chan2_raw - 1500`` [us] of every RC_CHANNELS (sorted by time; the
    pitch stick, proportional to eta: sitl_bridge.server.mapping), and every STATUSTEXT."""
    log = mavutil.mavlink_connection(str(tlog))
    t, v, texts = [], [], []
    while (m := log.recv_match(type=["RC_CHANNELS", "STATUSTEXT"])) is not None:
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        else:
            t.append(m.time_boot_ms / 1000.0)
            v.append(m.chan2_raw - 1500.0)
    order = np.argsort(t)
    return np.asarray(t)[order], np.asarray(v)[order], texts
