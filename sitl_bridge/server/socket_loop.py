"""The socket side of the SITL endpoint's loop: channels, reading input, dispatch, waiting.

:class:`SocketLoop` is a mixin of :class:`sitl_bridge.server.server.SitlServer` (which owns
the sockets, the vehicle and the counters it names): the channels telemetry goes out on
(UDP and the open TCP clients), reading input for at most :data:`INPUT_BUDGET_S` per loop turn,
accepting TCP clients, handing each message to the reader pace or the vehicle (one bad message
is counted and logged, never fatal), and the ``select`` that ends a loop turn.
"""

from __future__ import annotations

import select
import socket
import sys
import time
from collections.abc import Callable
from typing import Any

from sitl_bridge.server.pacing import ReaderPace
from sitl_bridge.server.transport import Channel, Peer, Signing, TcpChannel, TcpListener, UdpChannel
from sitl_bridge.server.vehicle import Vehicle

__all__ = ["SocketLoop", "INPUT_BUDGET_S", "UDP_BATCH"]

INPUT_BUDGET_S = 0.005  # wall time spent reading input per loop turn, at most
UDP_BATCH = 64


class SocketLoop:
    """The socket half of the server loop (a mixin: the attributes are the server's)."""

    udp: UdpChannel | None
    listener: TcpListener | None
    tcp_clients: list[TcpChannel]
    signing: Signing
    pace: ReaderPace | None
    vehicle: Vehicle
    handler_errors: int
    _link_seq: int
    _wake_r: socket.socket

    def _channels(self) -> list[Channel]:
        chans: list[Channel] = [self.udp] if self.udp is not None else []
        return chans + [c for c in self.tcp_clients if not c.closed]

    def _broadcast(self, msg: Any) -> None:
        for chan in self._channels():
            chan.send(msg)

    def _read_input(self) -> None:
        deadline = time.monotonic() + INPUT_BUDGET_S
        if self.listener is not None:
            self._accept()
        if self.udp is not None:
            udp = self.udp
            while time.monotonic() < deadline:
                if udp.receive(UDP_BATCH, lambda p, m: self._dispatch(p, m, udp)) < UDP_BATCH:
                    break
        for client in self.tcp_clients:
            if time.monotonic() >= deadline:
                break
            client.receive(self._dispatcher(client))

    def _accept(self) -> None:
        assert self.listener is not None
        while (conn := self.listener.accept()) is not None:
            sock, addr = conn
            self.tcp_clients.append(TcpChannel(self.signing, sock, addr, self._link_seq))
            self._link_seq = (self._link_seq % 255) + 1

    def _dispatcher(self, chan: Channel) -> Callable[[Peer, list[Any]], None]:
        return lambda peer, msgs: self._dispatch(peer, msgs, chan)

    def _dispatch(self, peer: Peer, msgs: list[Any], chan: Channel) -> None:
        out = (chan.send, self._broadcast)
        for msg in msgs:
            if self.pace is not None and self.pace.note(msg):
                continue
            try:
                self.vehicle.handle(msg, id(chan), out)
            except Exception as err:  # noqa: BLE001 - one bad message must not down the vehicle
                self.handler_errors += 1
                if self.handler_errors <= 10:
                    print(f"sitl_bridge: {peer.label}: {msg.get_type()} not handled: {err!r}",
                          file=sys.stderr)

    def _wait(self, timeout: float) -> None:
        socks: list[Any] = [self._wake_r]
        if self.udp is not None:
            socks.append(self.udp.sock)
        if self.listener is not None:
            socks.append(self.listener.sock)
        socks += [c.sock for c in self.tcp_clients]
        writers = [c.sock for c in self.tcp_clients if c.out]
        try:
            readable, _, _ = select.select(socks, writers, [], timeout)
        except (OSError, ValueError):
            return
        if self._wake_r in readable:
            try:
                self._wake_r.recv(64)
            except OSError:
                pass
