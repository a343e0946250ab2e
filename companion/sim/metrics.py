"""Figures of merit of a run: tracking error and link usage (the JSON of ``companion simulate``)."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np

from companion.sim.runner import SimResult


def summarize(res: SimResult, settle_s: float) -> dict[str, Any]:
    """rmse/max of ||e_p|| and setpoint rate over t >= settle_s; intervals over the whole run."""
    e = np.linalg.norm(res.e_p_m, axis=1)
    after = res.t_s >= settle_s - 1e-9
    t_end = float(res.t_s[-1]) if len(res.t_s) else 0.0
    window_s = max(t_end - settle_s, 0.0)
    tx_after = int(np.count_nonzero(res.tx_t_s >= settle_s - 1e-9))
    iv = np.diff(res.tx_t_s)

    def stat(fn: Any) -> float | None:
        return float(fn(iv)) if len(iv) else None

    finite = bool(np.all(np.isfinite(e)))
    return {
        "rmse_ep_m": float(np.sqrt(np.mean(e[after] ** 2))) if after.any() and finite else None,
        "max_ep_m": float(np.max(e[after])) if after.any() and finite else None,
        "final_ep_m": float(e[-1]) if finite else None,
        "setpoints_sent": int(len(res.tx_t_s)),
        "setpoints_per_s": tx_after / window_s if window_s > 0 else None,
        "sent_by_cause": dict(sorted(Counter(res.tx_cause).items())),
        "interval_s": {"min": stat(np.min), "median": stat(np.median), "max": stat(np.max)},
        "control_steps": int(len(res.t_s)),
        "min_thrust_n": float(np.min(res.thrust_n)),
        "min_r3_dot_r3d": float(np.min(res.r3_dot_r3d[after])) if after.any() else None,
        "simulated_s": t_end,
        "diverged": res.diverged,
        "wall_s": res.wall_s,
    }
