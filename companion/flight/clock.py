"""The autopilot's time now, from the state samples received (sans-I/O; ours).

Why: between state samples (a narrow downlink sends 10-25 per second) the flight core steps
the controller on the predictor's bridge (issue 13 item 3), and it needs the autopilot's time
*now* for that, in the autopilot's own clock (time_boot_ms), which under a lockstep simulator
(PX4 SITL --speed N, sitl-mock --speed N) runs N times the wall clock.  The estimate is the
newest sample's time plus the wall time since it arrived times the clock's rate, the rate
taken from the samples themselves over a window (lower envelope: a sample that arrives late
never drags the estimate back), plus the downlink's one-way delay when one is known (TIMESYNC).
The driver passes the wall times in; nothing here reads a clock.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(slots=True)
class AutopilotClock:
    """Wall (s, monotonic) -> autopilot time (s) from (time_boot, arrival) pairs."""

    window_s: float = 2.0  # wall time over which the clock's rate is measured, s
    max_rate: float = 50.0  # the fastest lockstep we believe, x real time
    max_bridge_s: float = 0.5  # never extrapolate further than this past a sample (wall), s
    downlink_delay_s: float = 0.0  # one-way delay of a sample before it arrives (autopilot s)
    _pairs: deque[tuple[float, float]] = field(default_factory=deque)  # (wall, boot)
    _rate: float = 1.0
    _newest: tuple[float, float] | None = None  # (wall, boot) of the newest sample

    def observe(self, boot_s: float, wall_s: float) -> None:
        """A state sample stamped ``boot_s`` (autopilot) arrived at ``wall_s``."""
        if self._newest is not None and boot_s <= self._newest[1]:
            return  # old or duplicate: it says nothing new about the clock
        if self._newest is not None and boot_s < self._newest[1] - 1.0:
            self._pairs.clear()  # a reboot: start over
        self._newest = (wall_s, boot_s)
        self._pairs.append((wall_s, boot_s))
        while self._pairs and wall_s - self._pairs[0][0] > self.window_s:
            self._pairs.popleft()
        if len(self._pairs) >= 2:
            (w0, b0), (w1, b1) = self._pairs[0], self._pairs[-1]
            if w1 - w0 > 0.2 * self.window_s:
                self._rate = min(max((b1 - b0) / (w1 - w0), 1.0 / self.max_rate), self.max_rate)

    @property
    def rate(self) -> float:
        """Autopilot seconds per wall second (1 in real time, N in an N x lockstep)."""
        return self._rate

    def now(self, wall_s: float,
            to_remote: Callable[[float], float] | None = None) -> float | None:
        """The autopilot's time at ``wall_s``, s, or None before the first sample.

        ``to_remote``: a wall -> autopilot time map that knows the link's one-way delay (the
        TIMESYNC offset, companion/link/timesync.py).  Without it "now" is the newest sample's
        stamp plus the time since it arrived, i.e. behind by that sample's own downlink delay,
        which jitters over a radio; with it, every sample's age is measured.  Either way it
        never runs more than ``max_bridge_s`` past the newest sample's arrival, and never
        before that sample's stamp.
        """
        if self._newest is None:
            return None
        w, b = self._newest
        if to_remote is not None:
            t = min(to_remote(wall_s), to_remote(w + self.max_bridge_s))
            return t if t >= b else b
        return b + self.downlink_delay_s + min(max(wall_s - w, 0.0), self.max_bridge_s) * self._rate
