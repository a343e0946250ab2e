"""The reference trajectory (40) and the position reports a MAVLink link would deliver of it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.config import ReferenceConfig

Vec3 = tuple[float, float, float]


def paper_reference(cfg: ReferenceConfig, t_s: float) -> Vec3:
    """(40): p_d = [sin t, cos t, z_sign (2 + 0.5 sin t)] + offset (m, NED)."""
    s = math.sin(t_s)
    o = cfg.offset_ned_m
    return (s + o[0], math.cos(t_s) + o[1], cfg.z_sign * (2.0 + 0.5 * s) + o[2])


@dataclass(frozen=True, slots=True)
class ReportSettings:
    """How the reference reaches the controller.

    rate_hz = 0 gives the ideal, continuous reference of the paper (a report every control
    step).  Otherwise reports are taken at ``rate_hz``, with Gaussian noise of ``noise_m`` (std,
    per axis), arrive ``latency_s`` later, and each is lost with probability ``drop``; no report
    is taken during ``gap_s = (start, duration)`` (a dropout).
    """

    rate_hz: float = 0.0
    noise_m: float = 0.0
    latency_s: float = 0.0
    drop: float = 0.0
    gap_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("rate_hz", "noise_m", "latency_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"--ref-{name.split('_')[0]}: must be >= 0, got {v}")
        if not 0.0 <= self.drop < 1.0:
            raise ValueError(f"--ref-drop: must be in [0, 1), got {self.drop}")
        if self.gap_s is not None and not (self.gap_s[0] >= 0.0 and self.gap_s[1] > 0.0):
            raise ValueError(f"--ref-gap: needs START >= 0 and DURATION > 0, got {self.gap_s}")


class ReportStream:
    """Position reports as a link delivers them; randomness from an injected generator."""

    def __init__(self, cfg: ReferenceConfig, settings: ReportSettings, rng: np.random.Generator):
        self._cfg = cfg
        self._s = settings
        self._rng = rng
        self._next_k = 0
        self._pending: list[tuple[float, float, Vec3]] = []  # (arrival, sample time, position)
        self._first = True

    def _sample(self, t_s: float) -> Vec3:
        p = paper_reference(self._cfg, t_s)
        if self._s.noise_m > 0.0:
            n = self._rng.standard_normal(3) * self._s.noise_m
            return (p[0] + float(n[0]), p[1] + float(n[1]), p[2] + float(n[2]))
        return p

    def arrivals(self, t_s: float, dt_s: float) -> list[tuple[float, Vec3]]:
        """Reports (sample time, position) that arrive in (t_s - dt_s, t_s], oldest first.

        The first report of a run is always delivered at t = 0, so a run starts with one.
        """
        s = self._s
        period = dt_s if s.rate_hz <= 0.0 else 1.0 / s.rate_hz
        while self._next_k * period <= t_s + 1e-9:
            ts = self._next_k * period
            self._next_k += 1
            in_gap = s.gap_s is not None and s.gap_s[0] <= ts < s.gap_s[0] + s.gap_s[1]
            lost = in_gap or (s.drop > 0.0 and self._rng.random() < s.drop)
            if self._first:
                self._pending.append((0.0, ts, self._sample(ts)))
                self._first = False
            elif not lost:
                self._pending.append((ts + s.latency_s, ts, self._sample(ts)))
        out = []
        while self._pending and self._pending[0][0] <= t_s + 1e-9:
            _, ts, pos = self._pending.pop(0)
            out.append((ts, pos))
        return out
