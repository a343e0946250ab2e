"""Make each event count: did the last setpoint arrive?  If not, send it again (sans-I/O).

PX4 streams ATTITUDE_TARGET on its onboard link (10 Hz) once a new body-rate setpoint has
reached its rate controller, with the rates it took (its thrust and time_boot_ms belong to an
older attitude setpoint, so only the rates are compared, as float32: what the wire carries).
An echo that matches the last setpoint sent confirms it; one that matches an older setpoint of
the last second (events faster than the round trip: over a SiK radio 15 of 16 echoes name a
setpoint that has been superseded since) says that one arrived, and the keep-alive below counts
from it; none within ``rtt + echo period + margin`` (autopilot seconds, the RTT from TIMESYNC,
companion/link/timesync.py; the echo period is ``1 / [link] echo_hz`` when a downlink plan asked
for that rate, else PX4's 0.1 s) means the setpoint or its echo was lost, and the held setpoint
goes out again with cause ``resend``:

* at most ``attempts`` resends per setpoint while a setpoint was confirmed within the last
  ``max_silence_s``;
* without limit (one per timeout) once none has been confirmed for ``max_silence_s``: PX4 leaves
  OFFBOARD 1 s (COM_OF_LOSS_T) after the last setpoint *arrived*, and a keep-alive every
  ``max_silence_s`` alone leaves, at loss p, a chance p^2 per second that none arrives.

* and the keep-alive itself starts early enough: with the loss p estimated from the echoes
  (each setpoint confirmed or timed out, an exponential average), ``k = log(eps) / log(p)``
  attempts ``ATTEMPT_SPACING_S`` apart must fit before the last confirmed setpoint's
  ``COM_OF_LOSS_T`` runs out, so fresh setpoints (cause ``keepalive``) go out from ``k``
  spacings + the one-way delay before that instant on, if that is sooner than
  ``max_silence_s`` after the last one (on a clean link: never sooner).

Guarding is off until the first matching echo (an autopilot that does not echo, or not yet in
OFFBOARD, gets no resends).  Known blind spot: two setpoints with the same rates but another
thrust look alike to the echo.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from companion.link.downlink import ECHO_HZ

if TYPE_CHECKING:
    from companion.config_flight import LinkConfig

ECHO_PERIOD_S = 1.0 / ECHO_HZ  # ATTITUDE_TARGET period of PX4's onboard default (10 Hz), s
OFFBOARD_LOSS_S = 1.0  # PX4's COM_OF_LOSS_T: OFFBOARD is left this long after the last arrival, s
MISS_PROBABILITY = 1e-4  # eps: allowed chance that every attempt of one window is lost
LOSS_GAIN = 0.05  # weight of one setpoint's outcome in the loss estimate
MAX_ATTEMPTS_PER_WINDOW = 8
# keep-alive attempts that cannot wait for an echo go out this far apart (PX4's default echo
# period, whatever rate the echo was asked for: MAX_ATTEMPTS_PER_WINDOW of them fit in 1 s), s
ATTEMPT_SPACING_S = ECHO_PERIOD_S
# an echo may name any setpoint sent within this long (beyond COM_OF_LOSS_T it proves nothing
# useful), and at most this many of them are kept
RECENT_S = OFFBOARD_LOSS_S
MAX_RECENT = 128


def as_float32(values: tuple[float, float, float]) -> tuple[float, float, float]:
    """The values as SET_ATTITUDE_TARGET / ATTITUDE_TARGET carry them (float32)."""
    a, b, c = struct.unpack("<3f", struct.pack("<3f", *values))
    return a, b, c


@dataclass(slots=True)
class DeliveryGuard:
    """Echo bookkeeping of the flight core (times: autopilot s)."""

    margin_s: float  # beyond rtt + ECHO_PERIOD_S, s
    attempts: int  # resends per setpoint while the link is known to work (0: guard off)
    max_silence_s: float  # the keep-alive bound: after this unconfirmed, resend without limit, s
    rtt_s: float = 0.0  # recent RTT in autopilot seconds (from LinkTiming)
    sent_rates: tuple[float, float, float] | None = None  # float32 of the last setpoint sent
    sent_t_s: float = 0.0  # when it (or its last resend) went out
    confirmed: bool = True
    confirmed_t_s: float | None = None  # send time of the newest confirmed setpoint
    resends: int = 0  # of the current setpoint
    echoes_seen: int = 0
    echoes_matched: int = 0
    loss: float = 0.02  # estimated chance that a setpoint or its echo is lost
    _resolved: bool = True  # the current setpoint's outcome is in ``loss`` already
    echo_period_s: float = ECHO_PERIOD_S  # ATTITUDE_TARGET's period ([link] echo_hz), s
    echoes_matched_older: int = 0  # echoes of a setpoint sent before the newest one
    # (float32 rates, send time) of the setpoints sent within the last RECENT_S, oldest first
    recent: list[tuple[tuple[float, float, float], float]] = field(default_factory=list)

    def on_send(self, t_s: float, omega_frd_rad_s: tuple[float, float, float],
                resend: bool) -> None:
        rates = as_float32(omega_frd_rad_s)
        if not self._resolved and t_s - self.sent_t_s >= self.timeout_s() - 1e-9:
            self._lost()  # superseded, unconfirmed after a whole timeout
        if not resend:
            self.resends = 0
        self.sent_rates, self.sent_t_s, self.confirmed = rates, t_s, False
        self._resolved = False
        self.recent.append((rates, t_s))
        while self.recent and (len(self.recent) > MAX_RECENT
                               or self.recent[0][1] < t_s - RECENT_S):
            self.recent.pop(0)

    def on_echo(self, omega_frd_rad_s: tuple[float, float, float]) -> None:
        self.echoes_seen += 1
        if self.sent_rates is not None and not self.confirmed \
                and as_float32(omega_frd_rad_s) == self.sent_rates:
            self.confirmed = True
            self.confirmed_t_s = self.sent_t_s
            self.echoes_matched += 1
            if not self._resolved:
                self._resolved = True
                self.loss *= 1.0 - LOSS_GAIN
            return
        # an echo of an older setpoint: a newer one was sent before the echo came back (events
        # faster than the round trip), but this one arrived, so PX4's COM_OF_LOSS_T restarted
        # then.  Of equal rates (a resend, a keep-alive) the oldest is taken: never later than
        # the truth.
        rates = as_float32(omega_frd_rad_s)
        after = self.confirmed_t_s if self.confirmed_t_s is not None else -math.inf
        for r, t in self.recent:
            if t > after and r == rates:
                self.confirmed_t_s = t
                self.echoes_matched_older += 1
                return

    def timeout_s(self) -> float:
        return self.rtt_s + self.echo_period_s + self.margin_s

    def keepalive_due(self, t_s: float) -> bool:
        """True when a fresh setpoint must go out now to arrive before COM_OF_LOSS_T runs out."""
        if self.attempts <= 0 or self.confirmed_t_s is None:
            return False
        p = min(max(self.loss, 1e-3), 0.9)
        k = min(MAX_ATTEMPTS_PER_WINDOW, max(1, math.ceil(math.log(MISS_PROBABILITY) / math.log(p))))
        start = self.confirmed_t_s + OFFBOARD_LOSS_S - 0.5 * self.rtt_s - k * ATTEMPT_SPACING_S
        return t_s >= start - 1e-9 and t_s - self.sent_t_s >= ATTEMPT_SPACING_S - 1e-9

    def due(self, t_s: float) -> bool:
        """True when the held setpoint should go out again now (cause ``resend``)."""
        if self.attempts <= 0 or self.confirmed_t_s is None or self.confirmed \
                or self.sent_rates is None or t_s - self.sent_t_s < self.timeout_s() - 1e-9:
            return False
        if not self._resolved:  # timed out: count it lost (or its echo: the same to us)
            self._lost()
        starving = t_s - self.confirmed_t_s >= self.max_silence_s - 1e-9
        return starving or self.resends < self.attempts

    def _lost(self) -> None:
        self._resolved = True
        self.loss = (1.0 - LOSS_GAIN) * self.loss + LOSS_GAIN

    def resent(self) -> None:
        self.resends += 1


def echo_period_s(link: LinkConfig) -> float:
    """ATTITUDE_TARGET's period in flight: what the downlink plan asks for (``1 / echo_hz``) when
    the link's capacity is known, else PX4's onboard default (the plan is made only then)."""
    return 1.0 / link.echo_hz if link.plans_downlink else ECHO_PERIOD_S
