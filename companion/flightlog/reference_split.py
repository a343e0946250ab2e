"""How much of a mock flight's tracking error is the reference's own (issue 13's error budget).

``rmse_true_ep_m`` (companion.demo.truth_metrics) is the true vehicle against the true target.
The companion never sees that target: it tracks the reference its conditioner made from the
target's late, noisy reports (companion.core.conditioning), and the step records of the
sidecar carry that reference (``p_target_ned_m``, the offset included) at every control step.
Against the mock's ground truth at the same instants, the error splits into

* ``rmse_true_ref_m``: the reference against the true target (+ offset): what the reports and
  their conditioning cost, whatever the vehicle does;
* ``rmse_true_follow_m``: the true vehicle against that reference: what the control loop, its
  link and its events cost.

Both over the window of ``rmse_true_ep_m`` (tracking, after ``settle_s``), as RMS of the
norm.  The two need not add in quadrature: when the vehicle lags the reference the way the
reference lags the target, the errors add; when it lags back towards the target, they cancel.
The step times are on the autopilot's clock as the companion estimated it (TIMESYNC), the
truth on the mock's own; the truth (100 Hz) is interpolated linearly to each step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

NONE = {"rmse_true_ref_m": None, "rmse_true_follow_m": None}


def _track_steps(sidecar: Path) -> tuple[np.ndarray, np.ndarray] | None:
    times, refs = [], []
    with sidecar.open(encoding="utf-8") as fh:
        for line in fh:
            if '"phase":"track"' not in line:
                continue
            try:
                sig = json.loads(line)["signals"]
            except (ValueError, KeyError, TypeError):
                continue  # a cut last line (kill -9) or a record of another kind
            ref = sig.get("p_target_ned_m")
            if ref is not None and len(ref) == 3:
                times.append(float(sig["t_s"]))
                refs.append([float(x) for x in ref])
    if not times:
        return None
    return np.asarray(times), np.asarray(refs)


def _truth(truth: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    t, p, g = [], [], []
    with truth.open(encoding="utf-8") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if rec.get("kind") != "state" or rec.get("target_p_ned_m") is None:
                continue
            t.append(rec["t_s"])
            p.append(rec["p_ned_m"])
            g.append(rec["target_p_ned_m"])
    if len(t) < 2:
        return None
    return np.asarray(t), np.asarray(p), np.asarray(g)


def reference_split(sidecar: Path, truth: Path, settle_s: float,
                    offset_ned_m: tuple[float, float, float]) -> dict[str, float | None]:
    """``rmse_true_ref_m`` and ``rmse_true_follow_m`` (module docstring), or None each when the
    flight has no tracking steps or the truth does not cover them."""
    try:
        steps, states = _track_steps(sidecar), _truth(truth)
    except OSError:
        return dict(NONE)
    if steps is None or states is None:
        return dict(NONE)
    t_step, ref = steps
    t_true, p_true, g_true = states
    keep = (t_step >= t_step[0] + settle_s) & (t_step >= t_true[0]) & (t_step <= t_true[-1])
    if not keep.any():
        return dict(NONE)
    ts, ref = t_step[keep], ref[keep]
    p = np.stack([np.interp(ts, t_true, p_true[:, i]) for i in range(3)], axis=1)
    g = np.stack([np.interp(ts, t_true, g_true[:, i]) for i in range(3)], axis=1)
    g = g + np.asarray(offset_ned_m, dtype=float)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(x * x, axis=1))))

    return {"rmse_true_ref_m": rms(ref - g), "rmse_true_follow_m": rms(p - ref)}
