"""Know the link: autopilot clock offset, round-trip time and one-way delay (sans-I/O).

TIMESYNC (msg 111) as PX4 answers it (``MavlinkTimesync::handle_message``): a request carries
``tc1 = 0`` and ``ts1`` = the sender's time in ns; PX4 replies with ``tc1`` = its own
``hrt_absolute_time`` in ns (time since boot, the clock of ``time_boot_ms``) and ``ts1`` echoed.
One exchange gives, in the companion's clock (``now_s``: whatever monotonic clock the driver
passes in; nothing here reads a clock):

    rtt = t_rx - ts1,        offset sample = tc1 - (ts1 + t_rx) / 2   (remote minus local, s)

the offset sample being exact when the two directions take equally long, and off by half their
difference otherwise.  What the estimator does with the samples, and why it differs from the
anchors it was measured against (PX4's ``Timesync`` and MAVROS's ``sys_time`` plugin):

* the offset is a line (offset + skew in s per s, against the real time of each sample, so lost
  exchanges do not bend it, and a clock at another rate, a mock at ``--speed 4`` whose ``tc1``
  advances 4 ns per local ns, is skew = 3) fitted through the last ``fit_window`` gated
  samples by Theil-Sen (median of the pairwise slopes).  A filter like theirs, a double
  exponential (Holt) smoother with a sigmoid gain schedule over a convergence window (they run
  10 Hz and 500 samples; gains raised here for 1 Hz), was tried first: with 40 ms of jitter
  and 30 % loss it erred by up to 178 ms and reset itself; the median fit stayed below 0.37 x
  (jitter + 1 ms) in 360 synthetic runs (docs/link-aware.md), and within 1.2 x jitter x rate +
  2 ms (worst 0.87 of it) in 30 000 drawn from 0-40 ms of exponential jitter, 0-40 % loss and
  clock rates 1-4 (tests/link/test_link_timesync.py);
* outliers on RTT: both anchors drop every sample with RTT above a *fixed* 10 ms, so over a
  radio (RTT 50-300 ms) they never converge.  Here a sample feeds the offset only if its RTT is
  within the ``gate_quantile`` of the recent RTTs plus ``gate_slack_s``: the exchanges that met
  the least queueing, whose offset error (half the asymmetry of their delays) is smallest;
* outliers on deviation (as theirs): once converged, a sample off the prediction by more than
  ``max(max_deviation_s, its RTT)`` is skipped; ``max_consecutive_deviation`` of them in a row
  mean the remote clock jumped (a reboot): the filter starts over;
* replies are matched to the requests still pending (``ts1``), so a duplicate, a stale reply
  or another system's exchange never becomes a sample.

One-way delay from telemetry: a sample stamped ``time_boot_ms`` by the autopilot and received at
``now_s`` is ``now_s - local(time_boot_ms)`` old, ``local()`` mapping autopilot time through the
offset.  It includes the autopilot's own sampling-to-send latency and inherits the offset's
error (half the up/down asymmetry), and ``time_boot_ms`` truncates to 1 ms (+0.5 ms on average).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

NS = 1e-9  # s per ns
MAX_KEPT = 200_000  # RTT / delay samples kept for the flight's percentiles


@dataclass(frozen=True, slots=True)
class TimesyncParams:
    """Settings of the estimator (times in the companion's clock, s)."""

    period_s: float = 1.0  # one TIMESYNC request this often (0 = never), s
    window: int = 16  # recent RTTs the gate is computed on
    gate_quantile: float = 0.5  # offset samples come from exchanges with RTT below this quantile
    gate_slack_s: float = 0.002  # ... plus this, s
    fit_window: int = 16  # gated samples the offset line is fitted through
    convergence_samples: int = 5  # converged (deviation check on) after this many samples
    max_deviation_s: float = 0.05  # a converged filter skips samples further off than this, s
    max_consecutive_deviation: int = 3  # ... and starts over after this many in a row
    max_pending: int = 8  # requests awaiting their reply (older ones are forgotten)
    delay_window: int = 100  # telemetry delays in the running median of LinkTiming
    # telemetry delays only once the line has this many samples: one sample has no skew, and a
    # mock at --speed 2 drifts 1 s per s off it (measured: -2.7 s "delays" through 30 % loss)
    delay_min_samples: int = 3

    def __post_init__(self) -> None:
        if self.period_s < 0 or self.window < 2 or self.convergence_samples < 1:
            raise ValueError("timesync: period_s >= 0, window >= 2, convergence_samples >= 1")
        if not 0.0 < self.gate_quantile <= 1.0:
            raise ValueError("timesync: gate_quantile must be in (0, 1]")


def quantile(values: Any, q: float) -> float:
    """Nearest-rank quantile of a non-empty iterable (q in [0, 1])."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def percentiles_ms(values_s: Any) -> dict[str, float | int | None]:
    """{median, p95, n} in ms of samples in s (None when there are none)."""
    s = sorted(values_s)
    if not s:
        return {"median": None, "p95": None, "n": 0}
    return {"median": 1e3 * quantile(s, 0.5), "p95": 1e3 * quantile(s, 0.95), "n": len(s)}


@dataclass(frozen=True, slots=True)
class TimesyncSample:
    """One answered exchange: RTT (s), offset sample (remote - local, s), and what it did."""

    rtt_s: float
    offset_sample_s: float
    used: str  # "filter", "high_rtt", "deviation", "reset"


class TimesyncEstimator:
    """Clock offset + skew, RTT and one-way delay of one autopilot link (see module docstring).

    Mutable and sans-I/O: the session calls :meth:`request` on its timer, :meth:`on_reply` for
    each TIMESYNC with ``tc1 != 0`` and :meth:`on_telemetry` for each state sample.
    """

    def __init__(self, params: TimesyncParams | None = None) -> None:
        self.p = params if params is not None else TimesyncParams()
        self._pending: deque[int] = deque(maxlen=self.p.max_pending)
        self._recent_rtt: deque[float] = deque(maxlen=self.p.window)
        self._recent_delay: deque[float] = deque(maxlen=self.p.delay_window)
        self.rtts_s: list[float] = []
        self.delays_s: list[float] = []
        self.sent = 0
        self.answered = 0
        self.unmatched = 0  # replies to no pending request (duplicates, strangers, stale)
        self.high_rtt = 0
        self.high_deviation = 0
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        """Forget the offset (a reboot, or too many deviating samples); RTT history stays."""
        self._n = 0
        self._fit: deque[tuple[float, float]] = deque(maxlen=self.p.fit_window)
        self._offset_s = 0.0
        self._skew = 0.0
        self._t_ref_s = 0.0
        self._dev_run = 0
        # (tc1 s, request sent s, RTT s) of the exchanges since the offset converged
        self._recent_uplink: deque[tuple[float, float, float]] = deque(maxlen=self.p.window)

    # ------------------------------------------------------------------ exchanges
    def request(self, now_s: float) -> int:
        """``ts1`` (ns, > 0) for a TIMESYNC request sent at ``now_s``; remembered until answered."""
        ts1 = max(1, round(now_s * 1e9))
        self._pending.append(ts1)
        self.sent += 1
        return ts1

    def on_reply(self, tc1_ns: int, ts1_ns: int, now_s: float) -> TimesyncSample | None:
        """An answer (``tc1`` = autopilot ns) received at ``now_s``; None if it matches nothing."""
        if ts1_ns not in self._pending or tc1_ns <= 0:
            self.unmatched += 1
            return None
        self._pending.remove(ts1_ns)
        t_tx = ts1_ns * NS
        rtt = now_s - t_tx
        if not (math.isfinite(rtt) and rtt >= 0.0):
            self.unmatched += 1
            return None
        self.answered += 1
        mid = 0.5 * (t_tx + now_s)
        sample = tc1_ns * NS - mid
        self._recent_rtt.append(rtt)
        if len(self.rtts_s) < MAX_KEPT:
            self.rtts_s.append(rtt)
        used = self._filter(sample, rtt, mid)
        if self.converged:  # the request's own trip: tc1 against its send time (mapped on read)
            self._recent_uplink.append((tc1_ns * NS, t_tx, rtt))
        return TimesyncSample(rtt, sample, used)

    def _filter(self, sample: float, rtt: float, mid: float) -> str:
        p = self.p
        if len(self._recent_rtt) >= 3 and rtt > quantile(self._recent_rtt, p.gate_quantile) \
                + p.gate_slack_s:
            self.high_rtt += 1
            return "high_rtt"
        if self.converged and abs(sample - self._predict(mid)) > \
                max(p.max_deviation_s, self.clock_rate * rtt):  # a sample is off by < rate rtt / 2
            self.high_deviation += 1
            self._dev_run += 1
            if self._dev_run < p.max_consecutive_deviation:
                return "deviation"
            self.resets += 1
            self.reset()
            self._update(sample, mid)
            return "reset"
        self._dev_run = 0
        self._update(sample, mid)
        return "filter"

    def _update(self, sample: float, mid: float) -> None:
        """Theil-Sen line through the window's gated samples: offset at the newest, skew (s/s).

        The slope is the median of the pairwise slopes, the level the median of the samples
        moved along it to the newest instant: half the samples may be wrong before it moves.
        """
        self._fit.append((mid, sample))
        self._n += 1
        pts = list(self._fit)
        t_ref = max(t for t, _ in pts)
        slopes = [(b[1] - a[1]) / (b[0] - a[0]) for i, a in enumerate(pts) for b in pts[i + 1:]
                  if b[0] - a[0] > 1e-6]
        skew = quantile(slopes, 0.5) if slopes else 0.0
        self._offset_s = quantile([y + skew * (t_ref - t) for t, y in pts], 0.5)
        self._skew, self._t_ref_s = skew, t_ref

    def _predict(self, local_s: float) -> float:
        return self._offset_s + self._skew * (local_s - self._t_ref_s)

    # ------------------------------------------------------------------ telemetry
    def on_telemetry(self, time_boot_ms: int, now_s: float) -> float | None:
        """Age (s, local clock) of a sample stamped ``time_boot_ms`` received at ``now_s``."""
        if self._n < max(1, self.p.delay_min_samples):
            return None
        delay = now_s - self.remote_to_local(time_boot_ms * 1e-3)
        if not math.isfinite(delay):
            return None
        self._recent_delay.append(delay)
        if len(self.delays_s) < MAX_KEPT:
            self.delays_s.append(delay)
        return delay

    # ------------------------------------------------------------------ read-out
    @property
    def synced(self) -> bool:
        """At least one offset sample taken."""
        return self._n > 0

    @property
    def converged(self) -> bool:
        return self._n >= self.p.convergence_samples

    @property
    def offset_s(self) -> float | None:
        """Autopilot time minus local time (s) now, at the last sample's instant."""
        return self._offset_s if self._n else None

    @property
    def clock_rate(self) -> float:
        """Autopilot seconds per local second (1 + skew; 1 before any sample)."""
        return 1.0 + self._skew

    def local_to_remote(self, local_s: float) -> float:
        return local_s + self._predict(local_s)

    def remote_to_local(self, remote_s: float) -> float:
        """Inverse of :meth:`local_to_remote` (linear: remote = local (1 + skew) + const)."""
        return (remote_s - self._offset_s + self._skew * self._t_ref_s) / (1.0 + self._skew)

    @property
    def rtt_recent_s(self) -> float | None:
        """Median RTT of the recent exchanges, s."""
        return quantile(self._recent_rtt, 0.5) if self._recent_rtt else None

    @property
    def uplink_recent_s(self) -> float | None:
        """Median one-way delay of the recent requests (local -> autopilot), s; None until
        the offset has converged.  Each is ``tc1`` (the autopilot's time as it answered)
        minus the request's send time mapped to the autopilot's clock, so it inherits the
        offset's error (half the up/down asymmetry of the gated exchanges)."""
        if not self._recent_uplink:
            return None
        # mapped with the offset line as it is now, so that the split of the round trip into
        # up and down stays the one the clock (local_to_remote) makes: a sample's age and this
        # delay then always add up to its round trip, however the line moved since
        ups = [min(max((tc1 - self.local_to_remote(t_tx)) / self.clock_rate, 0.0), rtt)
               for tc1, t_tx, rtt in self._recent_uplink]
        return quantile(ups, 0.5)

    @property
    def delay_recent_s(self) -> float | None:
        """Median one-way delay of the recent telemetry samples, s."""
        return quantile(self._recent_delay, 0.5) if self._recent_delay else None

    def summary(self) -> dict[str, Any]:
        """The figures of a flight (the run summary's ``link_delay_ms``, ``rtt_ms`` ...)."""
        return {
            "link_delay_ms": percentiles_ms(self.delays_s),
            "rtt_ms": percentiles_ms(self.rtts_s),
            "clock_offset_s": self.offset_s,
            "clock_rate": self.clock_rate if self.synced else None,
            "timesync": {"sent": self.sent, "answered": self.answered,
                         "unmatched": self.unmatched, "high_rtt": self.high_rtt,
                         "high_deviation": self.high_deviation, "resets": self.resets,
                         "converged": self.converged},
        }
