"""A two-socket UDP relay on loopback, driven by a sans-I/O channel (the asyncio edge only).

It sits between two UDP endpoints A and B and forwards each way through a *channel* that
decides what arrives when::

    endpoint A  <->  [port a | relay | port b]  <->  endpoint B
                  direction 0: datagrams from A, out of port b to B
                  direction 1: datagrams from B, out of port a to A

The channel is any object with ``push(direction, data, t_s)``, ``pop_due(t_s) -> [(direction,
data)]`` and ``next_due_s() -> float | None`` (:class:`Channel`); it reads no clock (time is
the relay's, in seconds since it opened) and owns all randomness.  Two users:
tests/faults/relay.py (independent faults per direction: loss, jitter, reordering, duplicates,
blackouts) and companion/linkemu (a radio: capacity, shared air time, queues, burst loss).

Addressing: a side's peer is where that side's output goes.  A peer given and not learned is
fixed; a learned side adopts the last address that sent to it (starting from the given one, or
from nothing: datagrams due before then are counted in ``no_peer``).  Construction does no I/O:
``await open_relay(...)`` binds; :class:`RelayThread` runs one on its own event loop in a
daemon thread, for blocking tests and benchmarks.
"""

from __future__ import annotations

import asyncio
import functools
import threading
from dataclasses import dataclass, field
from typing import Any, Protocol, Self

Address = tuple[str, int]


class Channel(Protocol):
    """What the relay drives: a sans-I/O model of both directions."""

    def push(self, direction: int, data: bytes, t_s: float) -> None: ...

    def pop_due(self, t_s: float) -> list[tuple[int, bytes]]: ...

    def next_due_s(self) -> float | None: ...


class _Side(asyncio.DatagramProtocol):
    def __init__(self, relay: Relay, side: int) -> None:
        self.relay = relay
        self.side = side

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.relay._on_datagram(self.side, data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        self.relay.send_errors += 1


@dataclass(slots=True)
class Relay:
    """Two UDP sockets around a channel; build it with :func:`open_relay`."""

    channel: Any  # a Channel
    peers: list[Address | None]  # [a_peer, b_peer]
    learn: tuple[bool, bool] = (True, True)  # a side that adopts the last sender as its peer
    transports: list[asyncio.DatagramTransport] = field(default_factory=list)
    ports: list[int] = field(default_factory=list)
    send_errors: int = 0
    no_peer: int = 0  # datagrams due while the destination was not known yet
    _loop: asyncio.AbstractEventLoop | None = None
    _t0: float = 0.0
    _timer: asyncio.TimerHandle | None = None
    _timer_at: float = float("inf")

    @property
    def a_port(self) -> int:
        return self.ports[0]

    @property
    def b_port(self) -> int:
        return self.ports[1]

    def now_s(self) -> float:
        """Seconds since the relay opened (the channel's clock)."""
        assert self._loop is not None
        return self._loop.time() - self._t0

    def set_peer(self, side: int, addr: Address, learn: bool = False) -> None:
        """Send side ``side``'s output to ``addr`` from now on (call in the relay's thread)."""
        self.peers[side] = addr
        learns = list(self.learn)
        learns[side] = learn
        self.learn = (learns[0], learns[1])

    def _on_datagram(self, side: int, data: bytes, addr: Address) -> None:
        if self.peers[side] is None or self.learn[side]:
            self.peers[side] = addr
        self.channel.push(side, data, self.now_s())
        self.flush()

    def flush(self) -> None:
        """Send whatever the channel says is due now, then wait for the next due time."""
        if self._timer is not None:
            self._timer.cancel()
        self._timer, self._timer_at = None, float("inf")
        if not self.transports:
            return  # closed
        for direction, data in self.channel.pop_due(self.now_s()):
            out_side = 1 - direction
            dest = self.peers[out_side]
            if dest is None:
                self.no_peer += 1
            else:
                self.transports[out_side].sendto(data, dest)
        self._arm_timer()

    def _arm_timer(self) -> None:
        due = self.channel.next_due_s()
        if due is None or self._loop is None:
            return
        if due < self._timer_at:
            if self._timer is not None:
                self._timer.cancel()
            self._timer_at = due
            self._timer = self._loop.call_at(self._t0 + due, self.flush)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        for t in self.transports:
            t.close()
        self.transports = []


async def open_relay(channel: Any, a_peer: Address | None, b_peer: Address | None, *,
                     learn: tuple[bool, bool] | None = None, bind: str = "127.0.0.1",
                     a_port: int = 0, b_port: int = 0) -> Relay:
    """Bind both sides (port 0: any free port) and start relaying through ``channel``.

    ``learn`` defaults to: a side learns its peer where none was given.  A bind failure is an
    ``OSError`` (the caller turns it into one line)."""
    learn = (a_peer is None, b_peer is None) if learn is None else learn
    relay = Relay(channel, [a_peer, b_peer], learn)
    loop = asyncio.get_running_loop()
    relay._loop = loop
    try:
        for side, port in ((0, a_port), (1, b_port)):
            transport, _ = await loop.create_datagram_endpoint(
                functools.partial(_Side, relay, side), local_addr=(bind, port))
            relay.transports.append(transport)  # type: ignore[arg-type]
            relay.ports.append(transport.get_extra_info("sockname")[1])
    except OSError:
        relay.close()
        raise
    relay._t0 = loop.time()
    relay._arm_timer()  # a channel may have something due by itself (a radio's status report)
    return relay


class RelayThread:
    """A relay on its own event loop in a daemon thread (for blocking tests and benchmarks).

    ``with RelayThread(channel, a_peer, b_peer) as r:`` then use ``r.a_port`` / ``r.b_port``;
    ``r.call(fn, ...)`` runs ``fn`` in the relay's thread (the channel is not shared across
    threads)."""

    def __init__(self, channel: Any, a_peer: Address | None, b_peer: Address | None,
                 **kwargs: Any) -> None:
        self._args = (channel, a_peer, b_peer)
        self._kwargs = kwargs
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self.relay: Relay | None = None

    def start(self) -> Self:
        self._thread.start()
        fut = asyncio.run_coroutine_threadsafe(open_relay(*self._args, **self._kwargs),
                                               self._loop)
        self.relay = fut.result(timeout=10)
        return self

    @property
    def a_port(self) -> int:
        assert self.relay is not None
        return self.relay.a_port

    @property
    def b_port(self) -> int:
        assert self.relay is not None
        return self.relay.b_port

    def call(self, fn: Any, *args: Any) -> Any:
        """``fn(*args)`` run in the relay's thread."""

        async def _call() -> Any:
            return fn(*args)

        return asyncio.run_coroutine_threadsafe(_call(), self._loop).result(timeout=10)

    def stop(self) -> None:
        if self.relay is not None:
            self._loop.call_soon_threadsafe(self.relay.close)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)
        if not self._thread.is_alive():
            self._loop.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
