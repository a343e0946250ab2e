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
``numpy.random.Generator`` it is given, so its unit tests are deterministic.  The asyncio edge
(sockets, ``loop.time()``, one timer) is companion/io/relay.py, shared with the radio link
emulator (companion/linkemu); :class:`FaultPair` makes the two directions its channel.
:class:`RelayThread` runs a relay in a background thread for blocking tests and benchmarks;
``python -m tests.faults.relay`` runs one from the command line.
"""

from __future__ import annotations

import argparse
import asyncio
import heapq
import struct
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from companion.io import relay as io_relay
from companion.io.relay import Address, Relay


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
    # the first this many datagrams carrying a DO_SET_MODE to AUTO.LAND (COMMAND_LONG 176 with
    # param2 4, param3 6) are dropped: a landing command lost, deterministically
    drop_land_commands: int = 0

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
    land_commands_dropped: int = 0  # by FaultProfile.drop_land_commands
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
        if self.stats.land_commands_dropped < p.drop_land_commands and carries_land_command(data):
            self.stats.land_commands_dropped += 1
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


def carries_land_command(data: bytes) -> bool:
    """A MAVLink 2 COMMAND_LONG DO_SET_MODE (176) to AUTO.LAND (param2 4, param3 6) in ``data``."""
    i = 0
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        n, flags = data[i + 1], data[i + 2]
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        payload = data[i + 10:i + 10 + n] + bytes(max(0, 33 - n))  # trailing zeros trimmed
        if msgid == 76 and len(payload) >= 33:
            params = struct.unpack_from("<7fH", payload)
            if params[7] == 176 and params[1] == 4.0 and params[2] == 6.0:
                return True
        i += 10 + n + 2 + (13 if flags & 1 else 0)
    return False


class FaultPair:
    """Both directions as one channel of :mod:`companion.io.relay` (0: a_to_b, 1: b_to_a)."""

    def __init__(self, a_to_b: FaultModel, b_to_a: FaultModel) -> None:
        self.models = (a_to_b, b_to_a)

    def push(self, direction: int, data: bytes, t_s: float) -> None:
        self.models[direction].push(t_s, data)

    def pop_due(self, t_s: float) -> list[tuple[int, bytes]]:
        return [(d, data) for d, m in enumerate(self.models) for data in m.pop_due(t_s)]

    def next_due_s(self) -> float | None:
        dues = [d for d in (m.next_due_s() for m in self.models) if d is not None]
        return min(dues) if dues else None

    def stats(self) -> dict[str, dict[str, int]]:
        return {"a_to_b": asdict(self.models[0].stats), "b_to_a": asdict(self.models[1].stats)}

    def pending(self) -> int:
        return sum(m.pending() for m in self.models)

    def blackout(self, start_s: float, duration_s: float) -> None:
        for model in self.models:
            model.profile = replace(model.profile, blackout_start_s=start_s,
                                    blackout_s=duration_s)


# ------------------------------------------------------------------ the asyncio edge
async def open_relay(a_peer: Address | None, b_peer: Address | None,
                     a_to_b: FaultProfile = FaultProfile(), b_to_a: FaultProfile = FaultProfile(),
                     seed: int = 0, bind: str = "127.0.0.1", a_port: int = 0,
                     b_port: int = 0) -> Relay:
    """Bind both sides (port 0: any free port) and start relaying (companion.io.relay's edge).

    A configured peer is fixed; a ``None`` peer is the last address that sent to that side.
    Each direction draws from its own generator, spawned from ``seed``."""
    rng_ab, rng_ba = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pair = FaultPair(FaultModel(a_to_b, rng_ab), FaultModel(b_to_a, rng_ba))
    return await io_relay.open_relay(pair, a_peer, b_peer, bind=bind, a_port=a_port,
                                     b_port=b_port)


class RelayThread(io_relay.RelayThread):
    """A fault relay in a daemon thread: ``with RelayThread(a_peer, b_peer, a_to_b=...,
    b_to_a=..., seed=1) as r:`` then ``r.a_port`` / ``r.b_port``; ``r.stats()`` is safe to call
    at any time."""

    def __init__(self, a_peer: Address | None, b_peer: Address | None, *,
                 a_to_b: FaultProfile = FaultProfile(), b_to_a: FaultProfile = FaultProfile(),
                 seed: int = 0, **kwargs: Any) -> None:
        rng_ab, rng_ba = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
        self.pair = FaultPair(FaultModel(a_to_b, rng_ab), FaultModel(b_to_a, rng_ba))
        super().__init__(self.pair, a_peer, b_peer, **kwargs)

    def stats(self) -> dict[str, dict[str, int]]:
        return self.call(self.pair.stats)  # type: ignore[no-any-return]

    def blackout(self, after_s: float, duration_s: float) -> None:
        """Both directions go dark ``after_s`` from now, for ``duration_s`` (s)."""
        assert self.relay is not None
        relay = self.relay
        self.call(lambda: self.pair.blackout(relay.now_s() + after_s, duration_s))

    def pending(self) -> int:
        return self.snapshot()[1]

    def snapshot(self) -> tuple[dict[str, dict[str, int]], int]:
        """The counts and the number of datagrams still held, read together in the relay's thread
        (read one after the other, a datagram can be delivered in between)."""
        return self.call(lambda: (self.pair.stats(), self.pair.pending()))  # type: ignore[no-any-return]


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
            print(f"relay stats {relay.channel.stats()}", flush=True)
            relay.close()

    try:
        asyncio.run(run())
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
