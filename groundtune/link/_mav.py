"""The one place that imports pymavlink: MAVLink 2 and the ardupilotmega dialect for everyone.

``MAVLINK20=1`` must be in the environment before :mod:`pymavlink.mavutil` is first imported,
otherwise it picks the MAVLink 1 dialect and cannot carry ids above 255 (AOA_SSA, PARAM_ERROR).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["mavlink", "mavutil", "MAVMessage", "new_codec"]

MAVMessage = mavlink.MAVLink_message


def new_codec(src_system: int = 255, src_component: int = 190) -> mavlink.MAVLink:
    """A bare MAVLink 2 encoder/decoder (no file), e.g. to pack or decode frames by hand."""
    codec = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    codec.robust_parsing = True
    return codec
