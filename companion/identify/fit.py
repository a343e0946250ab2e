"""Pure fits of ``companion identify``: numpy arrays in, numbers out; no file, socket or clock.

Three pieces:

* :func:`~companion.identify.signals.autopilot_time` maps the companion's wall clock to the
  autopilot's clock (``time_boot_ms``), which may run faster than the wall (PX4 lockstep
  ``--speed 4``, the mock's ``--speed N``) and not even at a constant rate (lockstep under load);
* :func:`fit_delay_lag` fits a pure delay ``D`` and a first-order lag ``tau`` (plus gain and
  offset) from a commanded signal to a measured one:

      y(t) = K x(t - D) + b,     tau x_dot = u - x,

  ``u`` the command held between transmissions (zero-order hold, as the autopilot holds it);
* (in companion/identify/signals.py, with the grid and the lag) ``smoothed_derivative`` /
  ``smooth`` for the vertical acceleration of the thrust fit.

**The delay, defined** (what the controller's predictor needs): a command's time is the
autopilot time of the newest state sample the companion had received when it sent the command
(:func:`autopilot_time`); ``D`` runs from there to the start of the response in the
telemetry's own time stamps.  So ``D`` is the whole loop's dead time as the companion sees it:
the sample's age when it was sent, the companion's own computing time, both link directions,
the autopilot's scheduling, and the delay of its estimator; ``tau`` is what is left of the
response's shape after that dead time (rate controller + motors + gyro filtering, lumped into
one first-order lag).

The fit: the command is put on a uniform grid (``GRID_S``), lagged exactly for each ``tau``
(the discrete lag of a held input), shifted by each ``D`` and sampled at the measurement
times; ``K`` and ``b`` come out of linear least squares.  A coarse grid over (D, tau) is
refined around its best point.  Quality: R^2 and NRMSE of the fit, the number of samples, and
the excitation (std and energy of the command over the fitted samples).  Too little
excitation or too few samples raise :class:`IdentificationError` with one line: never a number
that only looks like a result.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.identify.signals import (
    GRID_S,
    Grid,
    autopilot_time,
    first_order_lag,
    hold_on_grid,
    reboot_free,
    smooth,
    smoothed_derivative,
)

__all__ = [
    "GRID_S", "DelayLagFit", "Grid", "IdentificationError", "autopilot_time", "fit_delay_lag",
    "first_order_lag", "hold_on_grid", "reboot_free", "smooth", "smoothed_derivative",
]
MAX_DELAY_S = 0.3  # largest delay searched, s
MAX_TAU_S = 0.5  # largest lag searched, s
COARSE_DELAY_STEP_S = 0.002  # s
N_TAU = 40  # lags on the coarse grid (plus tau = 0)
MIN_SAMPLES = 100  # fewer fitted samples: no fit
SEGMENT_S = 2.0  # stretches screened one by one (fit_delay_lag), s
SEGMENT_MIN_SAMPLES = 50  # a stretch with fewer samples is not fitted on its own
SEGMENT_MIN_SHARE = 0.25  # a stretch is excited if its command's std is this share of the top
SEGMENT_UNEXPLAINED_FACTOR = 5.0  # left out: 1 - R^2 above this x the stretches' quartile ...
SEGMENT_UNEXPLAINED_FLOOR = 0.02  # ... and above this
SEGMENT_CONSISTENCY = 0.3  # left out: delay off the stretches' median by this x (D + tau) + 5 ms


class IdentificationError(ValueError):
    """The flight does not identify this quantity (no excitation, no data); one line."""


@dataclass(frozen=True, slots=True)
class DelayLagFit:
    """One fitted channel: y(t) = gain * lag_tau(u)(t - delay) + offset.

    ``input_std`` / ``input_energy`` are the command's std (unit of u) and the integral of its
    squared deviation over the fitted samples (unit^2 s); ``r2`` and ``nrmse`` (RMS residual /
    std of y) are over the fitted samples (stretches left out by the screening of
    :func:`fit_delay_lag`: ``excluded_fraction``; ``r2_all`` with them), ``n_samples`` counts
    them; ``at_bound`` says the best delay or lag lies on the
    edge of the searched range (then the value is a bound, not an estimate).
    """

    name: str
    delay_s: float
    tau_s: float
    gain: float
    offset: float
    r2: float
    nrmse: float
    rms_residual: float
    n_samples: int
    duration_s: float
    input_std: float
    input_energy: float
    at_bound: bool
    r2_all: float = math.nan  # R^2 over every sample, the stretches left out included
    excluded_fraction: float = 0.0  # share of the samples in stretches left out
    segments_used: int = 0  # excited stretches fitted on their own and kept
    segments_excited: int = 0  # excited stretches fitted on their own
    delay_spread_s: float = math.nan  # interquartile range of the kept stretches' delays, s
    tau_spread_s: float = math.nan  # ... of their lags, s

    def as_dict(self) -> dict[str, float | int | bool | str]:
        return {"delay_s": self.delay_s, "tau_s": self.tau_s, "gain": self.gain,
                "offset": self.offset, "r2": self.r2, "nrmse": self.nrmse,
                "rms_residual": self.rms_residual, "n_samples": self.n_samples,
                "duration_s": self.duration_s, "input_std": self.input_std,
                "input_energy": self.input_energy, "at_bound": self.at_bound,
                "r2_all": self.r2_all, "excluded_fraction": self.excluded_fraction,
                "segments_used": self.segments_used, "segments_excited": self.segments_excited,
                "delay_spread_s": _finite(self.delay_spread_s),
                "tau_spread_s": _finite(self.tau_spread_s)}


# ==================================================================== the fit
def fit_delay_lag(
    name: str,
    grid: Grid,
    u_grid: np.ndarray,
    t_meas_s: np.ndarray,
    y_meas: np.ndarray,
    *,
    multiplier: np.ndarray | None = None,
    post: Callable[[np.ndarray], np.ndarray] | None = None,
    max_delay_s: float = MAX_DELAY_S,
    max_tau_s: float = MAX_TAU_S,
    min_input_std: float = 0.0,
    min_samples: int = MIN_SAMPLES,
    segment_s: float = SEGMENT_S,
) -> DelayLagFit:
    """Fit y(t_m) = K mult_m post(lag_tau(u))(t_m - D) + b over the given samples.

    ``u_grid`` (grid.n,): the held command (finite over the range the samples need: from
    ``max_delay_s`` before the first sample); ``t_meas_s`` (n,) autopilot times of the samples
    to fit, ``y_meas`` (n,) their values; ``multiplier`` (n,) an optional known factor per
    sample (cos tilt for thrust); ``post`` an optional linear, time-invariant filter on the
    grid applied to the lagged command (the smoothing the measurement went through).

    Screening (``segment_s`` > 0): the samples are cut into stretches of ``segment_s`` and each
    stretch whose command varies (std >= ``min_input_std`` and >= SEGMENT_MIN_SHARE of the
    liveliest stretch's) is fitted on its own; a stretch whose fit leaves much more unexplained
    than the better ones (1 - R^2 above SEGMENT_UNEXPLAINED_FACTOR x their lower quartile, and above
    SEGMENT_UNEXPLAINED_FLOOR) is left out, and so is one whose delay is off the median of the
    others by more than SEGMENT_CONSISTENCY x (D + tau) + 5 ms (or its lag by twice that), when
    at least three stretches are left to take a median of: there the loop did not behave as one
    time-invariant system (a host or autopilot stall holds a stretch of commands back; seen on the mock on a
    loaded machine).  The result is one fit over the samples of the stretches kept (the quiet
    ones included); ``delay_spread_s`` / ``tau_spread_s`` are the interquartile ranges of the
    single-stretch fits kept.

    Raises IdentificationError when there are fewer than ``min_samples`` samples or the
    command's std over them is below ``min_input_std`` (no excitation).
    """
    t_m = np.asarray(t_meas_s, dtype=float)
    y = np.asarray(y_meas, dtype=float)
    keep = np.isfinite(t_m) & np.isfinite(y)
    pos = grid.index(t_m)
    keep &= (pos - max_delay_s / grid.dt_s >= 0) & (pos <= grid.n - 1)
    pos_i = np.clip(np.round(pos).astype(np.int64), 0, grid.n - 1)
    u_at = u_grid[pos_i]
    keep &= np.isfinite(u_at)
    mult = np.asarray(multiplier, dtype=float) if multiplier is not None else np.ones_like(t_m)
    keep &= np.isfinite(mult)
    order = np.argsort(t_m[keep], kind="stable")
    t_m, y, pos, mult, u_seen = (a[keep][order] for a in (t_m, y, pos, mult, u_at))
    n = int(y.size)
    if n < min_samples:
        raise IdentificationError(f"{name}: {n} usable samples (need {min_samples}): the flight "
                                  "has too little time with our setpoints in effect, in the air, "
                                  "tilt and thrust in range")
    u_std = float(np.std(u_seen))
    span = float(t_m[-1] - t_m[0])
    if not u_std >= min_input_std:
        raise IdentificationError(f"{name}: no excitation: the command's std is {u_std:.3g} "
                                  f"over {n} samples ({span:.1f} s), below {min_input_std:g}")
    sst = float(np.sum((y - np.mean(y)) ** 2))
    if not sst > 0.0:
        raise IdentificationError(f"{name}: the measured signal is constant over {n} samples")
    ch = _Channel(grid, _fill(u_grid), post, pos, y, mult, max_delay_s, max_tau_s)
    use = np.ones(n, dtype=bool)
    seg_fits: list[tuple[float, float, float]] = []
    n_seg = 0
    if segment_s > 0.0:
        use, seg_fits, n_seg = _screen(ch, t_m, u_seen, segment_s, min_input_std)
    sse, delay, tau, gain, offset = ch.search(use)
    resid_all = y - (gain * ch.predict(tau, delay, np.ones(n, dtype=bool)) + offset)
    n_in = int(use.sum())
    y_in = y[use]
    sst_in = float(np.sum((y_in - np.mean(y_in)) ** 2))
    at_bound = delay >= max_delay_s - COARSE_DELAY_STEP_S or tau >= 0.9 * max_tau_s
    u_in = u_seen[use]
    energy = float(np.sum((u_in - np.mean(u_in)) ** 2) * (span / max(n - 1, 1)))
    rms = math.sqrt(sse / n_in)
    kept = np.array(seg_fits) if seg_fits else np.zeros((0, 3))

    def iqr(col: int) -> float:
        if kept.shape[0] < 2:
            return math.nan
        q75, q25 = np.percentile(kept[:, col], [75, 25])
        return float(q75 - q25)

    return DelayLagFit(name=name, delay_s=delay, tau_s=tau, gain=gain, offset=offset,
                       r2=1.0 - sse / sst_in, nrmse=rms / math.sqrt(sst_in / n_in),
                       rms_residual=rms, n_samples=n_in, duration_s=span,
                       input_std=float(np.std(u_in)), input_energy=energy,
                       at_bound=bool(at_bound),
                       r2_all=1.0 - float(np.dot(resid_all, resid_all)) / sst,
                       excluded_fraction=1.0 - n_in / n, segments_used=int(kept.shape[0]),
                       segments_excited=n_seg, delay_spread_s=iqr(0), tau_spread_s=iqr(1))


class _Channel:
    """One channel's data and the model's predictions for it (see :func:`fit_delay_lag`)."""

    def __init__(self, grid: Grid, u: np.ndarray, post: Callable[[np.ndarray], np.ndarray] | None,
                 pos: np.ndarray, y: np.ndarray, mult: np.ndarray, max_delay_s: float,
                 max_tau_s: float) -> None:
        self.grid, self.u, self.post, self.pos, self.y, self.mult = grid, u, post, pos, y, mult
        self.max_delay_s, self.max_tau_s = max_delay_s, max_tau_s
        # history the lag needs before the first sample: the delay plus 6 lags
        self.pre = int((max_delay_s + 6.0 * max_tau_s) / grid.dt_s) + 2

    def _span(self, sel: np.ndarray) -> tuple[int, int]:
        p = self.pos[sel]
        lo = max(int(np.floor(p.min())) - self.pre, 0)
        return lo, min(int(np.ceil(p.max())) + 2, self.grid.n)

    def lagged(self, tau: float, lo: int, hi: int) -> np.ndarray:
        x = first_order_lag(self.u[lo:hi], tau, self.grid.dt_s)
        return self.post(x) if self.post is not None else x

    def predict(self, tau: float, delay_s: float, sel: np.ndarray) -> np.ndarray:
        lo, hi = self._span(sel)
        x = self.lagged(tau, lo, hi)
        xs = np.interp(self.pos[sel] - lo - delay_s / self.grid.dt_s, np.arange(hi - lo), x)
        return xs * self.mult[sel]

    def search(self, sel: np.ndarray) -> tuple[float, float, float, float, float]:
        """Least-squares (sse, delay, tau, gain, offset) over the samples ``sel``: a coarse grid
        of (delay, tau), then a fine one around its best point (fractional delays
        interpolated)."""
        dt = self.grid.dt_s
        lo, hi = self._span(sel)
        ys, ms = self.y[sel], self.mult[sel]
        taus = np.concatenate([[0.0], np.geomspace(0.002, self.max_tau_s, N_TAU)])
        step = max(int(round(COARSE_DELAY_STEP_S / dt)), 1)
        shifts = np.arange(0, int(self.max_delay_s / dt) + 1, step)
        pos_r = np.round(self.pos[sel]).astype(np.int64) - lo
        rows = np.clip(pos_r[None, :] - shifts[:, None], 0, hi - lo - 1)  # (delays, n)
        best = (math.inf, 0.0, 0.0, 1.0, 0.0)  # sse, delay, tau, gain, offset
        for tau in taus:
            sse, k, b = _linear_ls_rows(self.lagged(float(tau), lo, hi)[rows] * ms[None, :], ys)
            i = int(np.argmin(sse))
            if sse[i] < best[0]:
                best = (float(sse[i]), float(shifts[i] * dt), float(tau), float(k[i]),
                        float(b[i]))
        i_tau = int(np.argmin(np.abs(taus - best[2])))
        tau_lo = taus[max(i_tau - 1, 0)]
        tau_hi = taus[min(i_tau + 1, taus.size - 1)]
        fine_taus = np.unique(np.concatenate([[tau_lo],
                                              np.geomspace(max(tau_lo, 0.001), tau_hi, 25)]))
        fine_delays = np.arange(max(best[1] - COARSE_DELAY_STEP_S, 0.0),
                                min(best[1] + COARSE_DELAY_STEP_S, self.max_delay_s) + 1e-12,
                                dt / 2)
        grid_idx = np.arange(hi - lo)
        p_rel = self.pos[sel] - lo
        for tau in fine_taus:
            x = self.lagged(float(tau), lo, hi)
            for d in fine_delays:
                xs = np.interp(p_rel - d / dt, grid_idx, x) * ms
                sse1, k1, b1 = _linear_ls(xs, ys)
                if sse1 < best[0]:
                    best = (sse1, float(d), float(tau), k1, b1)
        return best


def _screen(ch: _Channel, t_m: np.ndarray, u_seen: np.ndarray, segment_s: float,
            min_input_std: float) -> tuple[np.ndarray, list[tuple[float, float, float]], int]:
    """(samples to use, (delay, tau, 1 - R^2) of every stretch kept, stretches excited)."""
    edges = np.arange(t_m[0], t_m[-1] + segment_s, segment_s)
    seg = np.clip(np.searchsorted(edges, t_m, side="right") - 1, 0, edges.size - 1)
    stds = np.array([np.std(u_seen[seg == k]) if np.count_nonzero(seg == k) > 1 else 0.0
                     for k in range(edges.size)])
    lively = (stds >= min_input_std) & (stds >= SEGMENT_MIN_SHARE * stds.max())
    fits: list[tuple[int, float, float, float]] = []
    for k in np.flatnonzero(lively):
        sel = seg == k
        if np.count_nonzero(sel) < SEGMENT_MIN_SAMPLES:
            continue
        sse, d, tau, _, _ = ch.search(sel)
        ys = ch.y[sel]
        sst = float(np.sum((ys - ys.mean()) ** 2))
        if sst > 0.0:
            fits.append((int(k), d, tau, sse / sst))
    if not fits:
        return np.ones(t_m.size, dtype=bool), [], 0
    unexplained = np.array([f[3] for f in fits])
    limit = max(SEGMENT_UNEXPLAINED_FACTOR * float(np.percentile(unexplained, 25)),
                SEGMENT_UNEXPLAINED_FLOOR)
    bad = {f[0] for f in fits if f[3] > limit}
    good = [f for f in fits if f[0] not in bad]
    if len(good) >= 3:  # a stretch well fitted, but by a loop much slower or faster than the rest
        d_med = float(np.median([f[1] for f in good]))
        tau_med = float(np.median([f[2] for f in good]))
        tol = SEGMENT_CONSISTENCY * (d_med + tau_med) + 0.005
        bad |= {f[0] for f in good if abs(f[1] - d_med) > tol or abs(f[2] - tau_med) > 2 * tol}
    use = ~np.isin(seg, list(bad))
    kept = [(f[1], f[2], f[3]) for f in fits if f[0] not in bad]
    return use, kept, len(fits)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _linear_ls(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(sse, k, b) of the least-squares line y = k x + b."""
    xm, ym = float(np.mean(x)), float(np.mean(y))
    dx = x - xm
    sxx = float(np.dot(dx, dx))
    if sxx <= 0.0:
        return float(np.sum((y - ym) ** 2)), 0.0, ym
    k = float(np.dot(dx, y - ym)) / sxx
    b = ym - k * xm
    r = y - (k * x + b)
    return float(np.dot(r, r)), k, b


def _linear_ls_rows(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_linear_ls` of every row of ``x`` (r, n) against ``y`` (n,): arrays (r,)."""
    xm = x.mean(axis=1)
    ym = float(np.mean(y))
    dx = x - xm[:, None]
    dy = y - ym
    sxx = np.einsum("ij,ij->i", dx, dx)
    sxy = dx @ dy
    safe = sxx > 0.0
    k = np.where(safe, sxy / np.where(safe, sxx, 1.0), 0.0)
    syy = float(np.dot(dy, dy))
    sse = syy - k * sxy
    b = ym - k * xm
    return sse, k, b


def _fill(u: np.ndarray) -> np.ndarray:
    """NaNs replaced by the nearest finite value before (or after, at the start)."""
    u = np.asarray(u, dtype=float).copy()
    ok = np.isfinite(u)
    if not ok.any():
        return np.zeros_like(u)
    idx = np.where(ok, np.arange(u.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(ok))
    idx[:first] = first
    return u[idx]
