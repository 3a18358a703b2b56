"""The relay accounts for every datagram: those the kernel dropped in front of its socket (its
thread not reading in time) are counted in ``socket_drops``, apart from the faults it injects."""

from __future__ import annotations

import socket
import sys
import time

import pytest

from groundtune.testing.relay import FaultRelay

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="SO_RXQ_OVFL is Linux's")

FLOOD = 40_000  # far more small datagrams than the relay's 4-MB buffer holds unread
LATER = 20  # sent once the relay reads: the kernel reports its drop count with later datagrams


def test_datagrams_the_kernel_dropped_before_the_relay_read_them_are_counted() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as target, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        target.bind(("127.0.0.1", 0))
        relay = FaultRelay(target.getsockname())  # not started: nobody reads its socket
        try:
            for _ in range(FLOOD):
                gcs.sendto(b"x" * 40, relay.address)
            relay.start()
            time.sleep(0.5)
            for _ in range(LATER):
                gcs.sendto(b"x" * 40, relay.address)
            end = time.monotonic() + 30.0
            while relay.stats["up"].received + relay.socket_drops < FLOOD + LATER:
                assert time.monotonic() < end, (relay.stats["up"], relay.socket_drops)
                time.sleep(0.05)
        finally:
            relay.stop()
    up = relay.stats["up"]
    assert relay.socket_drops > 0 and up.dropped == 0  # lost by the kernel, not a fault
    assert up.received + relay.socket_drops == FLOOD + LATER
