"""companion/io/relay.py with a pass-through channel over real sockets: who gets what, and how a
side's peer is given, fixed or learned (the link emulator relies on all three)."""

from __future__ import annotations

import socket
import time

import pytest

from companion.io.relay import RelayThread

pytestmark = pytest.mark.integration


class PassThrough:
    """Everything due at once, in arrival order."""

    def __init__(self) -> None:
        self.held: list[tuple[int, bytes]] = []

    def push(self, direction: int, data: bytes, t_s: float) -> None:
        self.held.append((direction, data))

    def pop_due(self, t_s: float) -> list[tuple[int, bytes]]:
        out, self.held = self.held, []
        return out

    def next_due_s(self) -> float | None:
        return None


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(10.0)  # generous: a loaded machine must not fail it
    return s


def test_given_peer_first_then_the_last_sender_and_a_fixed_side_stays_fixed() -> None:
    first, second, far, stranger = _sock(), _sock(), _sock(), _sock()
    try:
        with RelayThread(PassThrough(), first.getsockname(), far.getsockname(),
                         learn=(True, False)) as r:
            a, b = ("127.0.0.1", r.a_port), ("127.0.0.1", r.b_port)
            far.sendto(b"hello", b)  # side b's traffic goes to side a's given peer
            assert first.recv(100) == b"hello"
            second.sendto(b"up", a)  # direction 0: out of port b to the fixed far end
            assert far.recv(100) == b"up"
            far.sendto(b"again", b)  # side a learned: now to the last sender
            assert second.recv(100) == b"again"
            stranger.sendto(b"x", b)  # a sender on the fixed side does not redirect it
            assert second.recv(100) == b"x"
            second.sendto(b"up2", a)
            assert far.recv(100) == b"up2"
            assert r.call(lambda: r.relay.no_peer) == 0
    finally:
        for s in (first, second, far, stranger):
            s.close()


def test_no_peer_yet_is_counted_not_sent() -> None:
    far = _sock()
    try:
        with RelayThread(PassThrough(), None, far.getsockname()) as r:
            far.sendto(b"lost", ("127.0.0.1", r.b_port))
            deadline = time.monotonic() + 10.0
            while r.call(lambda: r.relay.no_peer) == 0 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert r.call(lambda: r.relay.no_peer) == 1
    finally:
        far.close()
