"""A mock flight's error against its ground truth, and how much of it is the reference's own.

``rmse_true_ep_m`` (:func:`truth_metrics`, what ``companion demo`` reports) is the true vehicle
against the true target, over the truth's states from ``settle_s`` after tracking began to its
end.  The companion never sees that target: it tracks the reference its conditioner made from the
target's late, noisy reports (companion.core.conditioning), and the step records of the
sidecar carry that reference (``p_target_ned_m``, the offset included) at every control step.
Against the mock's ground truth at the same instants, the error splits into

* ``rmse_true_ref_m``: the reference against the true target (+ offset): what the reports and
  their conditioning cost, whatever the vehicle does;
* ``rmse_true_follow_m``: the true vehicle against that reference: what the control loop, its
  link and its events cost.

Both over the same window, at the steps in it, as RMS of the norm (issue 13's error budget,
benchmarks/link_error_budget.py).  The two need not add in quadrature: when the vehicle lags
the reference the way the reference lags the target, the errors add; when it lags back
towards the target, they cancel.
The step times are on the autopilot's clock as the companion estimated it (TIMESYNC), the
truth on the mock's own; the truth (100 Hz) is interpolated linearly to each step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

NONE = {"rmse_true_ref_m": None, "rmse_true_follow_m": None}
NO_TRUTH = {"rmse_true_ep_m": None, "max_true_ep_m": None, **NONE}


def _track_steps(sidecar: Path) -> tuple[list[float], np.ndarray, np.ndarray]:
    """Every tracking step's time, and (times, references) of those that carry a reference."""
    track_t: list[float] = []
    times, refs = [], []
    with sidecar.open(encoding="utf-8") as fh:
        for line in fh:
            if '"phase":"track"' not in line:
                continue
            try:
                sig = json.loads(line)["signals"]
                t = float(sig["t_s"])
            except (ValueError, KeyError, TypeError):
                continue  # a cut last line (kill -9) or a record of another kind
            track_t.append(t)
            ref = sig.get("p_target_ned_m")
            if ref is not None and len(ref) == 3:
                times.append(t)
                refs.append([float(x) for x in ref])
    return track_t, np.asarray(times), np.asarray(refs).reshape(-1, 3)


def _truth(truth: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, true position, true target) of the truth's states that carry a target."""
    t, p, g = [], [], []
    with truth.open(encoding="utf-8") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a cut last line
            if rec.get("kind") != "state" or rec.get("target_p_ned_m") is None:
                continue
            t.append(rec["t_s"])
            p.append(rec["p_ned_m"])
            g.append(rec["target_p_ned_m"])
    return np.asarray(t, dtype=float), np.asarray(p).reshape(-1, 3), np.asarray(g).reshape(-1, 3)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1))))


def truth_metrics(sidecar: Path, truth: Path, settle_s: float,
                  offset_ned_m: tuple[float, float, float]) -> dict[str, float | None]:
    """``rmse_true_ep_m`` / ``max_true_ep_m`` (the truth's states in the window) and the split
    of the module docstring (the steps in it), each file read once; None where unknown."""
    try:
        track_t, t_step, ref = _track_steps(sidecar)
        t_true, p_true, g_true = _truth(truth)
    except OSError:
        return dict(NO_TRUTH)
    if not track_t:
        return dict(NO_TRUTH)
    off = np.asarray(offset_ned_m, dtype=float)
    t0, t1 = track_t[0] + settle_s, track_t[-1]
    out: dict[str, float | None] = dict(NO_TRUTH)
    window = (t_true >= t0) & (t_true <= t1)
    if window.any():
        e = np.linalg.norm(p_true[window] - g_true[window] - off, axis=1)
        out["rmse_true_ep_m"] = float(np.sqrt(np.mean(e * e)))
        out["max_true_ep_m"] = float(e.max())
    if len(t_true) < 2:
        return out
    keep = (t_step >= t0) & (t_step >= t_true[0]) & (t_step <= t_true[-1])
    if keep.any():
        ts, r = t_step[keep], ref[keep]
        p = np.stack([np.interp(ts, t_true, p_true[:, i]) for i in range(3)], axis=1)
        g = np.stack([np.interp(ts, t_true, g_true[:, i]) for i in range(3)], axis=1) + off
        out["rmse_true_ref_m"] = _rms(r - g)
        out["rmse_true_follow_m"] = _rms(p - r)
    return out

