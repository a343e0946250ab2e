"""The radio link's sans-I/O core: datagrams in with their arrival time, out when due.

``push(direction, datagram, t_s)`` offers a datagram (direction 0 = uplink, companion ->
autopilot; 1 = downlink) at time ``t_s`` (s, any monotonic base, non-decreasing across calls);
``pop_due(t_s)`` returns the datagrams delivered by then, as ``(direction, datagram)``;
``next_due_s()`` says when to ask again.  Nothing here reads a clock or a socket; the only
randomness is the ``numpy.random.Generator`` per direction handed in, drawn four times per
offered datagram whatever happens to it, so the same seed and the same input timing give the
same drops and delays.

What one datagram goes through, in order:

1. **Queue** (tail drop): it is refused (``dropped["queue"]``) when the bytes of its direction
   still waiting or on air plus its own would pass ``queue_bytes`` -- a radio's serial buffer
   overflowing.
2. **Air time**: ``len / capacity_bytes_s`` seconds on a server that sends one datagram at a
   time, first come first served within a direction.  ``duplex = "full"``: one server per
   direction.  ``"half"``: one server for both (one air time budget); when both directions
   have a datagram waiting it alternates between them, as a TDM radio gives each side its turn.
3. **Loss**: it used its air time, then is lost with probability ``loss`` (``"loss"``) or by a
   Gilbert-Elliott chain stepped once per datagram on air (state bad with P ``burst_p_enter``
   from good, good again with P ``burst_p_exit``; loss P ``burst_loss_good`` /
   ``burst_loss_bad`` in each state; ``"burst"``).  Stationary P(bad) = enter / (enter + exit),
   mean burst length 1 / exit datagrams.
4. **Delay**: delivered ``latency + U(0, jitter)`` after its air time ended, never before the
   datagram delivered before it in the same direction (in order, like a serial radio).

With ``[link] air = "tdm"`` (half duplex only) step 2 is a SiK radio pair's schedule instead
(companion/linkemu/tdm.py, after the firmware's tdm.c): a datagram reaches its radio over a
UART at ``serial_bytes_s`` (in order), the radios take turns in windows, each air packet
carries whole datagrams that fit what is left of the window, an idle radio yields its window;
the far radio writes each datagram out over its UART, and step 4 adds ``latency + U(0,
jitter)`` after that.  The round's phase is drawn once, from the uplink's generator.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from companion.linkemu.profile import DirectionProfile, LinkProfile
from companion.linkemu.tdm import TdmSchedule, TdmTiming

UPLINK, DOWNLINK = 0, 1
DIRECTION_NAMES = ("uplink", "downlink")
DROP_CAUSES = ("queue", "loss", "burst")


@dataclass(slots=True)
class DirectionCounts:
    """What one direction did (a mutable tally; :meth:`as_dict` for JSON)."""

    received: int = 0  # datagrams offered
    received_bytes: int = 0
    carried: int = 0  # datagrams delivered
    carried_bytes: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_CAUSES, 0))
    dropped_bytes: int = 0
    peak_queue_bytes: int = 0  # most bytes waiting or on air at once
    air_s: float = 0.0  # seconds of air time used by what has been sent (lost ones included)
    delay_sum_s: float = 0.0  # offered -> delivered, summed over carried datagrams
    delay_max_s: float = 0.0
    late_sum_s: float = 0.0  # how much later than due the caller popped them (the host's part)
    late_max_s: float = 0.0

    def as_dict(self) -> dict[str, object]:
        mean_ms = 1000.0 * self.delay_sum_s / self.carried if self.carried else None
        return {"received": self.received, "received_bytes": self.received_bytes,
                "carried": self.carried, "carried_bytes": self.carried_bytes,
                "dropped": dict(self.dropped), "dropped_total": sum(self.dropped.values()),
                "dropped_bytes": self.dropped_bytes, "peak_queue_bytes": self.peak_queue_bytes,
                "air_s": round(self.air_s, 6),
                "mean_delay_ms": None if mean_ms is None else round(mean_ms, 3),
                "max_delay_ms": round(1000.0 * self.delay_max_s, 3),
                "mean_late_ms": (round(1000.0 * self.late_sum_s / self.carried, 3)
                                 if self.carried else None),
                "max_late_ms": round(1000.0 * self.late_max_s, 3)}


@dataclass(frozen=True, slots=True)
class RadioStatus:
    """A SiK-like status report (the fields of MAVLink RADIO_STATUS, 109)."""

    t_s: float
    txbuf_free_pct: int  # free space in the uplink queue, % (MAVLink: "remaining free buffer")
    rxerrors: int  # datagrams lost on air, both directions, mod 2^16
    fixed: int  # datagrams dropped by the queues (no FEC here), mod 2^16
    rssi: int
    remrssi: int
    noise: int
    remnoise: int


@dataclass(slots=True)
class _Pending:
    seq: int  # order of arrival over both directions (ties of delivery time keep it)
    t_in_s: float
    data: bytes
    u_loss: float
    u_burst_step: float
    u_burst_loss: float
    u_jitter: float
    ready_s: float = 0.0  # when its last byte has reached its radio (TDM: over the UART)
    sent: int = 0  # TDM: bytes of it already on air (one larger than a packet goes in pieces)


class LinkChannel:
    """Both directions of one emulated radio link (see the module docstring).

    Parameters
    ----------
    profile : LinkProfile
    rngs : (numpy.random.Generator, numpy.random.Generator)
        Uplink's and downlink's randomness (:func:`seeded_rngs` makes them from one seed).
    """

    def __init__(self, profile: LinkProfile,
                 rngs: tuple[np.random.Generator, np.random.Generator]) -> None:
        self.profile = profile
        self._dirs: tuple[DirectionProfile, DirectionProfile] = (profile.uplink, profile.downlink)
        self._rngs = rngs
        self._half = profile.link.duplex == "half"
        cap = profile.link.capacity_bytes_s
        self._s_per_byte = 1.0 / cap if cap > 0 else 0.0
        self.counts = (DirectionCounts(), DirectionCounts())
        self._waiting: tuple[deque[_Pending], deque[_Pending]] = (deque(), deque())
        self._queued_bytes = [0, 0]  # waiting or on air
        # per direction, (t_end_s, bytes, air_s) of what is on air or waiting to be freed
        self._on_air: tuple[deque[tuple[float, int, float]], ...] = (deque(), deque())
        self._free_at = [0.0, 0.0]  # when each server is free (half duplex: index 0 only)
        self._last_served = DOWNLINK
        self._bad = [False, False]  # Gilbert-Elliott state per direction
        # deliveries per direction, in order: (t_due, seq, t_in, data, drop cause)
        self._out: tuple[deque[tuple[float, int, float, bytes, str | None]], ...] = (
            deque(), deque())
        self._last_due = [0.0, 0.0]
        self._seq = 0
        self._t_s = 0.0
        rs = profile.radio_status
        self._status_next_s: float | None = rs.period_s if rs.enabled else None
        self._tdm: TdmSchedule | None = None
        if profile.link.air == "tdm":
            timing = TdmTiming.from_air_rate(profile.link.tdm_air_rate_kbit_s,
                                             profile.link.tdm_max_window_ms)
            self._tdm = TdmSchedule(timing, float(rngs[UPLINK].uniform(0.0, timing.round_s)))
            serial = profile.link.serial_bytes_s or cap
            self._uart_s_per_byte = 1.0 / serial if serial > 0 else 0.0
            self._uart_in_free = [0.0, 0.0]
            self._uart_out_free = [0.0, 0.0]

    # ------------------------------------------------------------------ input
    def push(self, direction: int, data: bytes, t_s: float) -> None:
        """A datagram offered to ``direction`` at ``t_s`` (s, non-decreasing)."""
        t_s = max(t_s, self._t_s)
        self._advance(t_s)
        c = self.counts[direction]
        size = len(data)
        c.received += 1
        c.received_bytes += size
        u = self._rngs[direction].random(4)
        limit = self._dirs[direction].queue_bytes
        if limit > 0 and self._queued_bytes[direction] + size > limit:
            c.dropped["queue"] += 1
            c.dropped_bytes += size
            return
        ready_s = t_s
        if self._tdm is not None:  # its bytes cross the UART to the radio, one after another
            ready_s = max(t_s, self._uart_in_free[direction]) + size * self._uart_s_per_byte
            self._uart_in_free[direction] = ready_s
        self._waiting[direction].append(
            _Pending(self._seq, t_s, data, *(float(x) for x in u), ready_s=ready_s))
        self._seq += 1
        self._queued_bytes[direction] += size
        c.peak_queue_bytes = max(c.peak_queue_bytes, self._queued_bytes[direction])
        self._advance(t_s)

    # ------------------------------------------------------------------ output
    def pop_due(self, t_s: float) -> list[tuple[int, bytes]]:
        """Datagrams delivered at or before ``t_s``, in delivery order."""
        t_s = max(t_s, self._t_s)
        self._advance(t_s)
        due: list[tuple[float, int, int, bytes]] = []
        for d, out in enumerate(self._out):
            c = self.counts[d]
            while out and out[0][0] <= t_s:
                t_due, seq, t_in, data, cause = out.popleft()
                if cause is not None:
                    c.dropped[cause] += 1
                    c.dropped_bytes += len(data)
                    continue
                c.carried += 1
                c.carried_bytes += len(data)
                c.delay_sum_s += t_due - t_in
                c.delay_max_s = max(c.delay_max_s, t_due - t_in)
                c.late_sum_s += t_s - t_due
                c.late_max_s = max(c.late_max_s, t_s - t_due)
                due.append((t_due, seq, d, data))
        due.sort()
        return [(d, data) for _, _, d, data in due]

    def radio_status_due(self, t_s: float) -> list[RadioStatus]:
        """The status report due by ``t_s`` (one, even if several periods passed), or none."""
        rs = self.profile.radio_status
        if self._status_next_s is None or t_s < self._status_next_s:
            return []
        self._advance(max(t_s, self._t_s))
        while self._status_next_s <= t_s:
            self._status_next_s += rs.period_s
        limit = self._dirs[UPLINK].queue_bytes
        fill = self._queued_bytes[UPLINK] / limit if limit > 0 else 0.0
        lost = sum(c.dropped["loss"] + c.dropped["burst"] for c in self.counts)
        tail = sum(c.dropped["queue"] for c in self.counts)
        return [RadioStatus(t_s, max(0, min(100, round(100.0 * (1.0 - fill)))), lost % 65536,
                            tail % 65536, rs.rssi, rs.remrssi, rs.noise, rs.remnoise)]

    def next_due_s(self) -> float | None:
        """The next time ``pop_due`` (or ``radio_status_due``) has something to do."""
        times = [out[0][0] for out in self._out if out]
        if self._tdm is not None:
            if any(self._waiting):
                times.append(self._tdm.next_decision_s)
        elif (start := self._next_start()) is not None:
            times.append(start[0])
        if self._status_next_s is not None:
            times.append(self._status_next_s)
        return min(times) if times else None

    @property
    def tdm_timing(self) -> TdmTiming | None:
        """With ``air = "tdm"``: the schedule's timing (tdm.c's tdm_init), else None."""
        return None if self._tdm is None else self._tdm.timing

    @property
    def tdm_phase_s(self) -> float | None:
        """With ``air = "tdm"``: when the companion's radio's first window opens (s), else None."""
        return None if self._tdm is None else self._tdm.phase_s

    def queued_bytes(self, direction: int) -> int:
        """Bytes waiting or on air in ``direction`` (as of the last call)."""
        return self._queued_bytes[direction]

    def pending(self) -> int:
        """Datagrams accepted and not yet delivered or dropped."""
        return sum(len(w) for w in self._waiting) + sum(len(o) for o in self._out)

    def report(self) -> dict[str, dict[str, object]]:
        """Per direction: the counts, and ``pending`` (accepted, not yet delivered or dropped)."""
        return {name: {**self.counts[d].as_dict(),
                       "pending": len(self._waiting[d]) + len(self._out[d])}
                for d, name in enumerate(DIRECTION_NAMES)}

    # ------------------------------------------------------------------ the air
    def _server(self, direction: int) -> int:
        return 0 if self._half else direction

    def _next_start(self) -> tuple[float, int] | None:
        """(start time, direction) of the next transmission, if one is waiting."""
        best: tuple[float, int] | None = None
        if self._half:
            heads = [(w[0].t_in_s, d) for d, w in enumerate(self._waiting) if w]
            if not heads:
                return None
            start = max(self._free_at[0], min(t for t, _ in heads))
            ready = [d for t, d in heads if t <= start]
            # alternate when both sides have something: the one not served last goes
            d = ready[0] if len(ready) == 1 else 1 - self._last_served
            return start, d
        for d, w in enumerate(self._waiting):
            if w:
                start = max(self._free_at[d], w[0].t_in_s)
                if best is None or start < best[0]:
                    best = (start, d)
        return best

    def _advance(self, t_s: float) -> None:
        """Start every transmission that starts by ``t_s``; free the bytes that left."""
        self._t_s = t_s
        if self._tdm is not None:
            for start_s, end_s, d, n in self._tdm.advance(t_s, self._tdm_ready):
                self._transmit_packet(start_s, end_s, d, n)
        while self._tdm is None and (nxt := self._next_start()) is not None and nxt[0] <= t_s:
            self._transmit(*nxt)
        for d, on_air in enumerate(self._on_air):
            while on_air and on_air[0][0] <= t_s:
                _, size, air_s = on_air.popleft()
                self._queued_bytes[d] -= size
                self.counts[d].air_s += air_s  # counted once sent: never more than elapsed

    def _tdm_ready(self, d: int, t_s: float, room: int) -> tuple[int, bool]:
        """Bytes of radio ``d``'s next air packet at ``t_s`` within ``room`` (TdmSchedule's
        question): the whole datagrams that have reached it and fit, or a piece of one that no
        packet could ever hold; and whether one had reached it but did not fit."""
        assert self._tdm is not None
        total = 0
        for p in self._waiting[d]:
            rest = len(p.data) - p.sent
            if p.ready_s > t_s:
                break
            if total + rest <= room:
                total += rest
                continue
            if total == 0 and rest > self._tdm.timing.max_payload:
                total = room  # a piece of a datagram larger than any packet
            break
        w = self._waiting[d]
        return total, total == 0 and bool(w) and w[0].ready_s <= t_s

    def _transmit_packet(self, start_s: float, end_s: float, d: int, payload: int) -> None:
        """One TDM air packet of ``payload`` bytes of direction ``d``, head first; each datagram
        it completes leaves the far radio over its UART."""
        left = payload
        while left > 0:
            p = self._waiting[d][0]
            part = min(left, len(p.data) - p.sent)
            air_s = (end_s - start_s) * part / payload  # the packet's air time, shared by bytes
            self._on_air[d].append((end_s, part, air_s))
            p.sent += part
            left -= part
            if p.sent < len(p.data):  # the rest goes in a later packet
                break
            self._waiting[d].popleft()
            out_s = max(self._uart_out_free[d], end_s) + len(p.data) * self._uart_s_per_byte
            if self._fate(p, d, end_s, out_s):  # a lost one never reaches the far UART
                self._uart_out_free[d] = out_s

    def _transmit(self, start_s: float, d: int) -> None:
        p = self._waiting[d].popleft()
        size = len(p.data)
        air_s = size * self._s_per_byte
        end_s = start_s + air_s
        self._free_at[self._server(d)] = end_s
        self._last_served = d
        self._on_air[d].append((end_s, size, air_s))
        self._fate(p, d, end_s, end_s)

    def _fate(self, p: _Pending, d: int, end_s: float, out_s: float) -> bool:
        """Loss, then delivery ``latency + U(0, jitter)`` after ``out_s``, in order; delivered?"""
        prof = self._dirs[d]
        # Gilbert-Elliott: step the chain, then draw this datagram's fate in the new state
        if self._bad[d]:
            self._bad[d] = not p.u_burst_step < prof.burst_p_exit
        else:
            self._bad[d] = p.u_burst_step < prof.burst_p_enter
        cause: str | None = None
        if p.u_loss < prof.loss:
            cause = "loss"
        elif p.u_burst_loss < (prof.burst_loss_bad if self._bad[d] else prof.burst_loss_good):
            cause = "burst"
        if cause is None:
            t_due = max(out_s + prof.latency_s + p.u_jitter * prof.jitter_s, self._last_due[d])
            self._last_due[d] = t_due
        else:  # counted when its air time ends; never holds back a datagram behind it
            t_due = end_s
        self._out[d].append((t_due, p.seq, p.t_in_s, p.data, cause))
        return cause is None


def seeded_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent uplink and downlink generators from one seed."""
    up, down = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    return up, down
