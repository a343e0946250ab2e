"""A loopback UDP fault relay: loss, delay with jitter, reordering, duplication, blackouts.

It sits between two UDP endpoints A and B on 127.0.0.1 and forwards each way through its own
seeded fault model::

    endpoint A  <->  [port a | relay | port b]  <->  endpoint B
                  a_to_b: datagrams from A, out of port b to B
                  b_to_a: datagrams from B, out of port a to A

Between the companion and the mock: start the relay with ``b_peer`` = the mock's onboard port
and ``a_peer`` = the port the companion listens on; start the mock with ``--onboard-remote
127.0.0.1:<relay.b_port>`` and point the companion at ``127.0.0.1:<relay.a_port>``.  A peer left
``None`` is learned from the last sender on that side.

Shape (as ../shared/STYLE.md asks): :class:`FaultModel` is sans-I/O -- it is fed
``push(t_s, data)`` and asked ``pop_due(t_s)``, reads no clock and draws only from the
``numpy.random.Generator`` it is given, so its unit tests are deterministic.  :class:`Relay` is
the thin asyncio edge (sockets, ``loop.time()``, one timer).  :class:`RelayThread` runs a relay
in a background thread for blocking tests and benchmarks; ``python -m tests.faults.relay`` runs
one from the command line.
"""

from __future__ import annotations

import argparse
import asyncio
import functools
import heapq
import threading
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Self

import numpy as np

Address = tuple[str, int]


@dataclass(frozen=True, slots=True)
class FaultProfile:
    """Faults of one direction (all probabilities per datagram, times in seconds)."""

    loss: float = 0.0  # probability a datagram is dropped
    delay_s: float = 0.0  # base one-way delay, s
    jitter_s: float = 0.0  # delay drawn uniformly in [delay - jitter, delay + jitter], s
    reorder: float = 0.0  # probability a datagram is held back by reorder_delay_s (overtaken)
    reorder_delay_s: float = 0.02  # extra hold of a reordered datagram, s
    duplicate: float = 0.0  # probability a second copy is delivered
    duplicate_gap_s: float = 0.001  # the copy arrives this much after the original, s
    blackout_start_s: float = 0.0  # start of the blackout, s after the relay started
    blackout_s: float = 0.0  # length of the blackout (0: none); everything in it is dropped

    def __post_init__(self) -> None:
        for name in ("loss", "reorder", "duplicate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]")
        for name in ("delay_s", "jitter_s", "reorder_delay_s", "duplicate_gap_s",
                     "blackout_start_s", "blackout_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")

    def in_blackout(self, t_s: float) -> bool:
        return self.blackout_s > 0.0 and \
            self.blackout_start_s <= t_s < self.blackout_start_s + self.blackout_s


@dataclass(slots=True)
class FaultStats:
    """What one direction did (mutable tally)."""

    received: int = 0
    lost: int = 0  # dropped by the loss draw
    blacked_out: int = 0  # dropped inside the blackout window
    reordered: int = 0
    duplicated: int = 0
    delivered: int = 0  # datagrams handed out by pop_due (copies included)


class FaultModel:
    """Sans-I/O fault model of one direction: ``push`` datagrams, ``pop_due`` what is due.

    Parameters
    ----------
    profile : FaultProfile
    rng : numpy.random.Generator
        The only randomness: one loss draw, one delay draw, one reorder draw and one duplicate
        draw per datagram, in that order (so a seed gives the same faults whatever the timing).
    """

    def __init__(self, profile: FaultProfile, rng: np.random.Generator) -> None:
        self.profile = profile
        self.rng = rng
        self.stats = FaultStats()
        self._heap: list[tuple[float, int, bytes]] = []
        self._n = 0

    def push(self, t_s: float, data: bytes) -> None:
        """A datagram arrived at time ``t_s`` (s, the relay's clock)."""
        p = self.profile
        self.stats.received += 1
        u_loss, u_delay, u_reorder, u_dup = self.rng.random(4)
        if p.in_blackout(t_s):
            self.stats.blacked_out += 1
            return
        if u_loss < p.loss:
            self.stats.lost += 1
            return
        delay = max(0.0, p.delay_s + (2.0 * u_delay - 1.0) * p.jitter_s)
        if u_reorder < p.reorder:
            delay += p.reorder_delay_s
            self.stats.reordered += 1
        self._schedule(t_s + delay, data)
        if u_dup < p.duplicate:
            self.stats.duplicated += 1
            self._schedule(t_s + delay + p.duplicate_gap_s, data)

    def _schedule(self, t_due_s: float, data: bytes) -> None:
        heapq.heappush(self._heap, (t_due_s, self._n, data))
        self._n += 1

    def pop_due(self, t_s: float) -> list[bytes]:
        """Datagrams due at or before ``t_s``, in delivery order."""
        out: list[bytes] = []
        while self._heap and self._heap[0][0] <= t_s:
            out.append(heapq.heappop(self._heap)[2])
        self.stats.delivered += len(out)
        return out

    def next_due_s(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    def pending(self) -> int:
        return len(self._heap)


# ------------------------------------------------------------------ the asyncio edge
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
    """Two UDP sockets and a fault model per direction; build it with :func:`open_relay`."""

    models: tuple[FaultModel, FaultModel]  # (a_to_b, b_to_a)
    peers: list[Address | None]  # [a_peer, b_peer]
    transports: list[asyncio.DatagramTransport] = field(default_factory=list)
    ports: list[int] = field(default_factory=list)
    send_errors: int = 0
    no_peer: int = 0  # datagrams due while the destination was not known yet
    _loop: asyncio.AbstractEventLoop | None = None
    _t0: float = 0.0
    _timer: asyncio.TimerHandle | None = None
    _timer_at: float = float("inf")
    _learn: tuple[bool, bool] = (True, True)  # a side whose peer was not configured

    @property
    def a_port(self) -> int:
        return self.ports[0]

    @property
    def b_port(self) -> int:
        return self.ports[1]

    def now_s(self) -> float:
        assert self._loop is not None
        return self._loop.time() - self._t0

    def _on_datagram(self, side: int, data: bytes, addr: Address) -> None:
        if self.peers[side] is None or self._learn[side]:
            self.peers[side] = addr
        self.models[side].push(self.now_s(), data)
        self._flush()

    def _flush(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self._timer, self._timer_at = None, float("inf")
        t = self.now_s()
        for side, model in enumerate(self.models):
            out_side = 1 - side
            dest = self.peers[out_side]
            for data in model.pop_due(t):
                if dest is None:
                    self.no_peer += 1
                else:
                    self.transports[out_side].sendto(data, dest)
        self._arm_timer()

    def _arm_timer(self) -> None:
        dues = [d for d in (m.next_due_s() for m in self.models) if d is not None]
        if not dues or self._loop is None:
            return
        due = min(dues)
        if due < self._timer_at:
            if self._timer is not None:
                self._timer.cancel()
            self._timer_at = due
            self._timer = self._loop.call_at(self._t0 + due, self._flush)

    def stats(self) -> dict[str, dict[str, int]]:
        return {"a_to_b": asdict(self.models[0].stats), "b_to_a": asdict(self.models[1].stats)}

    def blackout(self, after_s: float, duration_s: float) -> None:
        """Both directions go dark ``after_s`` from now, for ``duration_s`` (s)."""
        start = self.now_s() + after_s
        for model in self.models:
            model.profile = replace(model.profile, blackout_start_s=start,
                                    blackout_s=duration_s)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        for t in self.transports:
            t.close()
        self.transports = []


async def open_relay(a_peer: Address | None, b_peer: Address | None,
                     a_to_b: FaultProfile = FaultProfile(), b_to_a: FaultProfile = FaultProfile(),
                     seed: int = 0, bind: str = "127.0.0.1", a_port: int = 0,
                     b_port: int = 0) -> Relay:
    """Bind both sides (port 0: any free port) and start relaying.

    A configured peer is fixed; a ``None`` peer is the last address that sent to that side.
    Each direction draws from its own generator, spawned from ``seed``."""
    rng_ab, rng_ba = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    relay = Relay((FaultModel(a_to_b, rng_ab), FaultModel(b_to_a, rng_ba)), [a_peer, b_peer])
    relay._learn = (a_peer is None, b_peer is None)
    loop = asyncio.get_running_loop()
    relay._loop = loop
    for side, port in ((0, a_port), (1, b_port)):
        transport, _ = await loop.create_datagram_endpoint(
            functools.partial(_Side, relay, side), local_addr=(bind, port))
        relay.transports.append(transport)  # type: ignore[arg-type]
        relay.ports.append(transport.get_extra_info("sockname")[1])
    relay._t0 = loop.time()
    return relay


class RelayThread:
    """A relay on its own event loop in a daemon thread (for blocking tests and benchmarks).

    ``with RelayThread(a_peer, b_peer, a_to_b=..., b_to_a=..., seed=1) as r:`` then use
    ``r.a_port`` / ``r.b_port``; ``r.stats()`` is safe to call at any time."""

    def __init__(self, a_peer: Address | None, b_peer: Address | None, **kwargs: Any) -> None:
        self._args = (a_peer, b_peer)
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
        """``fn(*args)`` run in the relay's thread (its state is not shared across threads)."""

        async def _call() -> Any:
            return fn(*args)

        return asyncio.run_coroutine_threadsafe(_call(), self._loop).result(timeout=10)

    def stats(self) -> dict[str, dict[str, int]]:
        assert self.relay is not None
        return self.call(self.relay.stats)

    def blackout(self, after_s: float, duration_s: float) -> None:
        assert self.relay is not None
        self.call(self.relay.blackout, after_s, duration_s)

    def pending(self) -> int:
        return self.snapshot()[1]

    def snapshot(self) -> tuple[dict[str, dict[str, int]], int]:
        """The counts and the number of datagrams still held, read together in the relay's thread
        (read one after the other, a datagram can be delivered in between)."""
        assert self.relay is not None
        relay = self.relay

        def _snapshot() -> tuple[dict[str, dict[str, int]], int]:
            return relay.stats(), sum(m.pending() for m in relay.models)

        return self.call(_snapshot)  # type: ignore[no-any-return]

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


# Named profiles of issue 7 (the same for both directions unless a caller says otherwise).
PROFILES: dict[str, FaultProfile] = {
    "none": FaultProfile(),
    "loss10": FaultProfile(loss=0.10),
    "loss30": FaultProfile(loss=0.30),
    "delay50": FaultProfile(delay_s=0.050, jitter_s=0.010),
    "reorder": FaultProfile(reorder=0.10, reorder_delay_s=0.020),
    "duplicate": FaultProfile(duplicate=0.10),
    "blackout2s": FaultProfile(blackout_start_s=5.0, blackout_s=2.0),
}


def _host_port(text: str) -> Address:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.faults.relay --a-peer H:P --b-peer H:P --profile loss10 --seed 1``."""
    ap = argparse.ArgumentParser(prog="relay", description=__doc__.splitlines()[0])
    ap.add_argument("--a-peer", type=_host_port, help="endpoint A (default: learned)")
    ap.add_argument("--b-peer", type=_host_port, help="endpoint B (default: learned)")
    ap.add_argument("--a-port", type=int, default=0)
    ap.add_argument("--b-port", type=int, default=0)
    ap.add_argument("--profile", choices=sorted(PROFILES), default="none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    args = ap.parse_args(argv)
    profile = PROFILES[args.profile]

    async def run() -> None:
        relay = await open_relay(args.a_peer, args.b_peer, profile, profile, args.seed,
                                 a_port=args.a_port, b_port=args.b_port)
        print(f"relay ready a_port={relay.a_port} b_port={relay.b_port}", flush=True)
        try:
            await asyncio.sleep(args.duration if args.duration > 0 else 1e9)
        finally:
            print(f"relay stats {relay.stats()}", flush=True)
            relay.close()

    try:
        asyncio.run(run())
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
