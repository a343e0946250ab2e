"""Signals for the fits of ``companion identify``: the autopilot's clock, a uniform time grid,
held commands, an exact first-order lag and a zero-phase smoothing (pure: arrays in, arrays out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

GRID_S = 0.0005  # resolution of the command grid, s


# ==================================================================== clocks
def autopilot_time(wall_query_s: np.ndarray, wall_s: np.ndarray, boot_s: np.ndarray,
                   max_age_s: float = 0.5) -> np.ndarray:
    """Autopilot time (s) at the wall instants ``wall_query_s``, from received state samples.

    ``wall_s`` (sorted) are the receive stamps of the samples, ``boot_s`` their ``time_boot_ms``
    / 1000.  The estimate is the newest autopilot time received by the query instant,

        N(w) = max boot_j over wall_j <= w,

    the upper envelope of time_boot_ms against receive time: a sample delivered late (stale)
    never pulls it back, and it needs no model of the clock's rate, which under PX4's lockstep
    varies with the host's load.  For a sent command this is exactly "the autopilot time of the
    newest state sample when the command was sent", the origin of the loop delay the fit
    measures.  NaN where nothing was received within ``max_age_s`` (wall) before the query.
    Shapes: (m,) in, (m,) out.
    """
    wq = np.asarray(wall_query_s, dtype=float)
    w = np.asarray(wall_s, dtype=float)
    b = np.asarray(boot_s, dtype=float)
    out = np.full(wq.shape, np.nan)
    if w.size == 0:
        return out
    newest = np.maximum.accumulate(b)
    h = np.searchsorted(w, wq, side="right") - 1  # last sample at or before each query
    hc = np.clip(h, 0, None)
    ok = (h >= 0) & (wq - w[hc] <= max_age_s)
    out[ok] = newest[hc][ok]
    return out


def reboot_free(boot_s: np.ndarray, jump_back_s: float = 1.0) -> np.ndarray:
    """Mask (n,) of the samples after the last backwards jump of ``boot_s`` (a reboot)."""
    b = np.asarray(boot_s, dtype=float)
    mask = np.ones(b.shape, dtype=bool)
    if b.size < 2:
        return mask
    running = np.maximum.accumulate(b)
    drops = np.flatnonzero(b[1:] < running[:-1] - jump_back_s)
    if drops.size:
        mask[: int(drops[-1]) + 1] = False
    return mask


# ==================================================================== signals on a grid
@dataclass(frozen=True, slots=True)
class Grid:
    """A uniform time grid t_k = t0_s + k dt_s, k = 0..n-1 (autopilot seconds)."""

    t0_s: float
    dt_s: float
    n: int

    @staticmethod
    def covering(t_start_s: float, t_end_s: float, dt_s: float = GRID_S) -> Grid:
        """From at or before ``t_start_s`` to at or after ``t_end_s``; t0 a multiple of dt, so
        millisecond time stamps fall on grid points."""
        t0 = math.floor(t_start_s / dt_s) * dt_s
        return Grid(t0, dt_s, int(math.ceil((t_end_s - t0) / dt_s)) + 1)

    @property
    def t_s(self) -> np.ndarray:
        return self.t0_s + self.dt_s * np.arange(self.n)

    def index(self, t_s: np.ndarray) -> np.ndarray:
        """Fractional grid position of the times ``t_s``."""
        return (np.asarray(t_s, dtype=float) - self.t0_s) / self.dt_s


def hold_on_grid(grid: Grid, t_cmd_s: np.ndarray, u_cmd: np.ndarray) -> np.ndarray:
    """The commands (sorted times) held on the grid: u at t_k is the last command at or before
    t_k; NaN before the first one.  Shape (grid.n,)."""
    idx = np.searchsorted(np.asarray(t_cmd_s, dtype=float), grid.t_s, side="right") - 1
    u = np.asarray(u_cmd, dtype=float)
    out = np.where(idx >= 0, u[np.clip(idx, 0, max(u.size - 1, 0))], np.nan) if u.size else \
        np.full(grid.n, np.nan)
    return out


def smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of ``width`` samples applied twice (a triangle of 2 width - 1),
    edges averaged over what exists; zero phase.  Shape preserved."""
    if width <= 1:
        return np.asarray(x, dtype=float)
    y = np.asarray(x, dtype=float)
    for _ in range(2):
        c = np.concatenate([[0.0], np.cumsum(y)])
        n = y.size
        half = width // 2
        lo = np.clip(np.arange(n) - half, 0, n)
        hi = np.clip(np.arange(n) - half + width, 0, n)
        y = (c[hi] - c[lo]) / (hi - lo)
    return y


def smoothed_derivative(grid: Grid, t_s: np.ndarray, x: np.ndarray, width: int) -> np.ndarray:
    """d/dt of the samples (t_s, x) interpolated linearly onto the grid and ``smooth``-ed with
    ``width``: the same filter :func:`fit_delay_lag` applies to its model with ``post``.
    Shape (grid.n,)."""
    xg = np.interp(grid.t_s, t_s, x)
    return np.gradient(smooth(xg, width), grid.dt_s)


def first_order_lag(u: np.ndarray, tau_s: float, dt_s: float) -> np.ndarray:
    """Exact discrete first-order lag of a held input (zero-order hold over ``dt_s``), starting
    at rest at ``u[0]``: x[k+1] = a x[k] + (1 - a) u[k], a = exp(-dt / tau).  Shape kept."""
    if tau_s <= 0.0:
        return u.copy()
    a = math.exp(-dt_s / tau_s)
    u0 = u[0]
    return lfilter([0.0, 1.0 - a], [1.0, -a], u - u0) + u0
