"""A SiK radio pair's TDM air schedule, after ArduPilot/SiK Firmware/radio/tdm.c (sans-I/O).

Used by :class:`companion.linkemu.channel.LinkChannel` for a profile with ``[link] air =
"tdm"``.  What tdm.c does, and what is kept here:

* **Timing** (``tdm_init``), from the air rate in kbit/s without Golay ECC: a byte takes
  ``(8 + 8e6 / (air x 1000)) // 16 + 1`` ticks of 16 us; an air packet costs ``packet_latency
  = 13 x ticks_per_byte + 13`` ticks on top of its bytes and its 4 B trailer; each radio owns a
  transmit window of ``3 x (packet_latency + 248 x ticks_per_byte)`` ticks (at most the
  MAX_WINDOW parameter: 131 ms by default, SiK's knob for lower latency), and ``2 x
  packet_latency`` of silence separates the windows; no packet is larger than the window
  holds.  AIR_SPEED 64: 144 us per byte, 2.08 ms, 113.4 ms windows, 4.16 ms silence, a 235 ms
  round.
* **Who sends** (``tdm_serial_loop``): a radio sends in its own window; after each air packet
  it waits ``packet_latency``.  A packet carries what has reached the radio over its UART and
  fits what is left of the window (``max_xmit``), at most 248 B; whole datagrams here (SiK's
  MAVLink framing keeps frames whole), except one larger than a packet can ever hold, which
  goes in pieces (delivered with its last).  A radio that may send and has nothing sends a
  zero-length packet and gives up the rest of the window (``transmit_yield``); once the owner
  has yielded, the other radio may send in it (``bonus_transmit``) until it too has nothing.
  A yield is not taken back, so a window both radios were idle in stays silent to its end.
* Not kept: the statistics packet (sent instead of one yield twice a second), frequency
  hopping, listen-before-talk, duty cycle, the preamble-detect wait, and the synchronisation
  itself (the two radios are taken as locked, the round's phase drawn once per link).

Side 0 is the companion's radio (the uplink), side 1 the vehicle's (the downlink); window
``k`` (starting at ``phase + k x (window + silence)``) belongs to side ``k % 2``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

TICK_S = 16e-6  # tdm.c's timer2 tick
TRAILER_BYTES = 4  # struct tdm_trailer: window/flags + crc
MAX_PACKET_BYTES = 252  # MAX_PACKET_LENGTH
MAX_WINDOW_MS = 131  # PARAM_MAX_WINDOW's default and its 13-bit limit


@dataclass(frozen=True, slots=True)
class TdmTiming:
    """tdm_init()'s numbers, in ticks, for one air rate."""

    ticks_per_byte: int
    packet_latency: int
    window: int
    silence: int
    max_payload: int = MAX_PACKET_BYTES - TRAILER_BYTES

    @classmethod
    def from_air_rate(cls, air_rate_kbit_s: int, max_window_ms: int = MAX_WINDOW_MS) -> TdmTiming:
        """``max_window_ms``: SiK's MAX_WINDOW parameter (131 by default, its largest)."""
        tpb = (8 + 8_000_000 // (air_rate_kbit_s * 1000)) // 16 + 1
        latency = (8 + 10 // 2) * tpb + 13
        window = min(3 * (latency + (MAX_PACKET_BYTES - TRAILER_BYTES) * tpb),
                     max_window_ms * (1000 // 16), 0x1FFF)
        # packet_set_max_xmit: no packet larger than the window holds
        payload = min(MAX_PACKET_BYTES - TRAILER_BYTES, (window - latency) // tpb)
        return cls(tpb, latency, window, 2 * latency, payload)

    @property
    def byte_s(self) -> float:
        return self.ticks_per_byte * TICK_S

    @property
    def packet_latency_s(self) -> float:
        return self.packet_latency * TICK_S

    @property
    def window_s(self) -> float:
        return self.window * TICK_S

    @property
    def silence_s(self) -> float:
        return self.silence * TICK_S

    @property
    def round_s(self) -> float:
        return 2.0 * (self.window + self.silence) * TICK_S

    def packet_air_s(self, payload_bytes: int) -> float:
        """On-air time of one packet with this payload (flight_time_estimate)."""
        return (self.packet_latency + (payload_bytes + TRAILER_BYTES) * self.ticks_per_byte) * TICK_S

    def as_dict(self) -> dict[str, float]:
        return {"byte_us": round(self.byte_s * 1e6, 1),
                "packet_latency_ms": round(1000.0 * self.packet_latency_s, 2),
                "window_ms": round(1000.0 * self.window_s, 1),
                "silence_ms": round(1000.0 * self.silence_s, 2),
                "round_ms": round(1000.0 * self.round_s, 1)}


# ready(side, t_s, room_bytes) -> (bytes of one air packet from what has reached the radio by
# t_s, at most room_bytes (0: nothing); whether a datagram had reached it but did not fit)
ReadyFn = Callable[[int, float, int], tuple[int, bool]]


class TdmSchedule:
    """The air decisions of both radios, made in time order up to the caller's "now".

    :meth:`advance` takes the decisions due by ``t_s`` and returns the air packets started, as
    ``(start_s, end_s, side, payload_bytes)``; it asks ``ready`` what each radio holds.  It must
    only be asked for times at which everything offered before them is known (the channel's
    pushes come in time order, and a datagram reaches a radio after its UART transfer).
    """

    def __init__(self, timing: TdmTiming, phase_s: float) -> None:
        self.timing = timing
        self._period_s = timing.window_s + timing.silence_s
        self._k = 0
        self._t_s = phase_s  # the next decision
        self._phase_s = phase_s
        self._owner_yielded = False
        self._bonus_yielded = False

    @property
    def phase_s(self) -> float:
        return self._phase_s

    @property
    def next_decision_s(self) -> float:
        return self._t_s

    def _window(self, k: int) -> tuple[float, float]:
        start = self._phase_s + k * self._period_s
        return start, start + self.timing.window_s

    def _next_window(self) -> None:
        self._k += 1
        self._t_s = max(self._t_s, self._window(self._k)[0])
        self._owner_yielded = self._bonus_yielded = False

    def advance(self, t_s: float, ready: ReadyFn) -> list[tuple[float, float, int, int]]:
        tm = self.timing
        started: list[tuple[float, float, int, int]] = []
        while self._t_s <= t_s:
            _, w1 = self._window(self._k)
            if self._t_s >= w1:
                self._next_window()
                continue
            owner = self._k % 2
            if not self._owner_yielded:
                side = owner
            elif not self._bonus_yielded:
                side = 1 - owner
            else:  # both gave it up: silent to its end
                self._next_window()
                continue
            room = int((w1 - self._t_s - tm.packet_latency_s) / tm.byte_s) - TRAILER_BYTES - 1
            if room < 1:
                self._next_window()
                continue
            payload, blocked = ready(side, self._t_s, min(room, tm.max_payload))
            if payload:
                end = self._t_s + tm.packet_air_s(payload)
                started.append((self._t_s, end, side, payload))
                self._t_s = end + tm.packet_latency_s  # transmit_wait after a packet
            elif blocked:  # a datagram waits that does not fit what is left: next window
                self._next_window()
            else:  # nothing to send: a zero-length packet gives the window up
                if side == owner:
                    self._owner_yielded = True
                else:
                    self._bonus_yielded = True
                self._t_s += tm.packet_air_s(0)
        return started
