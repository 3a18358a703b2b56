"""MAVLink 2 signing of the SITL endpoint: the protected messages, the signing clock and
:class:`Signing` (the key, the refused-message counts, the cross-peer replay check, and the
configuration of pymavlink parsers and senders).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["Signing", "signing_timestamp_now", "PROTECTED_MSG_IDS"]

#: Messages refused unless correctly signed (when signing is on).
PROTECTED_MSG_IDS = frozenset({
    mavlink.MAVLINK_MSG_ID_PARAM_SET, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT, mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL,
    mavlink.MAVLINK_MSG_ID_SETUP_SIGNING, mavlink.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE,
    mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAVLINK_MSG_ID_PARAM_EXT_SET,
})

# 10 µs units since 2015-01-01 (MAVLink 2 signing timestamp)
_SIGNING_EPOCH_UNIX_S = 1420070400


def signing_timestamp_now() -> int:
    """Current MAVLink 2 signing timestamp (10 µs since 2015-01-01 UTC)."""
    return int((time.time() - _SIGNING_EPOCH_UNIX_S) * 100_000)


@dataclass
class Signing:
    """Optional MAVLink 2 signing: the 32-byte key and the count of refused messages."""

    key: bytes | None = None
    rejected: int = 0
    rejected_by_id: dict[int, int] = field(default_factory=dict)
    verified: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def allow_unsigned(self, _mav: mavlink.MAVLink, msg_id: int) -> bool:
        """pymavlink callback: accept unsigned/badly signed frames except the protected ones."""
        if msg_id in PROTECTED_MSG_IDS:
            self.rejected += 1
            self.rejected_by_id[msg_id] = self.rejected_by_id.get(msg_id, 0) + 1
            return False
        return True

    def fresh(self, msg: mavlink.MAVLink_message) -> bool:
        """False for a signed message not newer than the last one verified on its stream.

        Each peer has its own parser, whose replay check only knows that peer's traffic: a
        signed frame captured from the ground station and sent again from another address
        would pass it. This check shares the verified timestamps of every stream (link id,
        system, component) across peers; a stale one is refused and counted.
        """
        if self.key is None or not msg.get_signed():
            return True
        stamp = int.from_bytes(bytes(msg.get_msgbuf()[-12:-6]), "little")
        stream = (msg.get_link_id() or 0, msg.get_srcSystem(), msg.get_srcComponent())
        if stamp <= self.verified.get(stream, -1):
            self.rejected += 1
            self.rejected_by_id[msg.get_msgId()] = self.rejected_by_id.get(msg.get_msgId(), 0) + 1
            return False
        self.verified[stream] = stamp
        return True

    def configure_parser(self, mav: mavlink.MAVLink) -> None:
        """Make ``mav`` verify incoming signatures (no-op without a key)."""
        if self.key is not None:
            mav.signing.secret_key = self.key
            mav.signing.timestamp = signing_timestamp_now()
            mav.signing.allow_unsigned_callback = self.allow_unsigned
            mav.signing.sign_outgoing = False

    def configure_sender(self, mav: mavlink.MAVLink, link_id: int) -> None:
        """Make ``mav`` sign what it packs (no-op without a key)."""
        if self.key is not None:
            mav.signing.secret_key = self.key
            mav.signing.timestamp = signing_timestamp_now()
            mav.signing.link_id = link_id
            mav.signing.sign_outgoing = True
