"""The relay's bandwidth limit over loopback: throughput within 10 % of the limit, the excess
dropped (bounded queue), an unlimited direction untouched."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from groundtune.testing.relay import FaultRelay, Faults

LIMIT_B_S = 6000.0
SIZE = 100


def _blast(relay_addr, target, seconds, offered_b_s):
    """Send SIZE-byte datagrams through the relay at ``offered_b_s``; the (time, bytes) of
    every datagram the target received."""
    got: list[tuple[float, int]] = []
    stop = threading.Event()

    def receive():
        target.settimeout(0.1)
        while not stop.is_set():
            try:
                data = target.recv(65535)
            except TimeoutError:
                continue
            got.append((time.monotonic(), len(data)))

    rx = threading.Thread(target=receive, daemon=True)
    rx.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        t0 = time.monotonic()
        sent = 0
        while (now := time.monotonic()) - t0 < seconds:
            while sent * SIZE < (now - t0) * offered_b_s:
                tx.sendto(bytes(SIZE), relay_addr)
                sent += 1
            time.sleep(0.002)
    time.sleep(0.6)  # the queue drains
    stop.set()
    rx.join(1.0)
    return got, sent


@pytest.fixture
def target():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s
    s.close()


def test_throughput_within_ten_percent_of_the_limit_and_excess_dropped(target):
    faults = Faults(bandwidth_bytes_s=LIMIT_B_S)
    with FaultRelay(target.getsockname(), to_target=faults) as relay:
        got, sent = _blast(relay.address, target, 3.0, 3 * LIMIT_B_S)
        st = relay.stats["up"]
    assert len(got) > 20
    span = got[-1][0] - got[0][0]
    rate = sum(n for _, n in got[1:]) / span
    assert abs(rate - LIMIT_B_S) <= 0.1 * LIMIT_B_S, rate
    assert st.overflow > 0.5 * sent  # two thirds of the offered load cannot pass
    assert st.forwarded + st.overflow == st.received


def test_without_a_limit_the_offered_load_passes(target):
    with FaultRelay(target.getsockname()) as relay:
        got, sent = _blast(relay.address, target, 1.0, 3 * LIMIT_B_S)
        assert relay.stats["up"].overflow == 0
    assert len(got) >= 0.95 * sent


def test_bad_bandwidth_is_refused():
    with pytest.raises(ValueError, match="bandwidth_bytes_s"):
        Faults(bandwidth_bytes_s=-1.0)
