"""Figures of merit of a flight, accumulated step by step (pure; the JSON of ``companion run``).

e_p is against the reference the companion used (p_d as conditioned), like ``companion simulate``
against its reference; the window starts ``settle_s`` after tracking began, in autopilot time.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any


class TrackingMetrics:
    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self.sent_by_cause: Counter[str] = Counter()
        self._sq_sum = 0.0
        self._max = 0.0
        self._n = 0
        self._sent_in_window = 0
        self._t_first: float | None = None
        self._t_last: float | None = None
        self.tracking_s = 0.0

    def count_sent(self, cause: str) -> None:
        self.sent_by_cause[cause] += 1

    def add(self, t_since_track_s: float, ep_norm_m: float, sent: bool) -> None:
        """One tracking step, ``t_since_track_s`` after tracking began."""
        self.tracking_s = t_since_track_s
        if t_since_track_s < self.settle_s - 1e-9 or not math.isfinite(ep_norm_m):
            return
        if self._t_first is None:
            self._t_first = t_since_track_s
        self._t_last = t_since_track_s
        self._sq_sum += ep_norm_m * ep_norm_m
        self._max = max(self._max, ep_norm_m)
        self._n += 1
        self._sent_in_window += int(sent)

    def summary(self) -> dict[str, Any]:
        window = (self._t_last - self._t_first) \
            if self._t_first is not None and self._t_last is not None else 0.0
        return {
            "rmse_ep_m": math.sqrt(self._sq_sum / self._n) if self._n else None,
            "max_ep_m": self._max if self._n else None,
            "setpoints_sent": int(sum(self.sent_by_cause.values())),
            "setpoints_per_s": self._sent_in_window / window if window > 0 else None,
            "sent_by_cause": dict(sorted(self.sent_by_cause.items())),
            "tracking_s": self.tracking_s,
            "metrics_window_s": window,
            "control_steps_in_window": self._n,
        }
