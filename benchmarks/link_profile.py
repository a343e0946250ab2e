"""Where the link profile (configs/mock_case2_lowrate.toml) comes from: a grid over the trigger's
threshold y, the position gain K_1 and the reference smoother's bandwidth.

    python benchmarks/link_profile.py [--seeds 5] [--workers 2]

In-process simulations (``companion.tradeoff``, the same code as ``companion tradeoff``) of the
flight config with 20 Hz / 5 mm target reports, control and trigger checked every 10 ms as
``companion run`` does on 100 Hz telemetry; means over seeds, sorted by setpoints per second;
``*`` marks the points no other point beats in both RMSE and rate (the Pareto front).

With body rates held between events, the loop refreshes them at a rate its bandwidth sets: a
larger threshold (smaller y) makes each excursion larger more than it makes events rarer; a
slower position loop (K_1) or a smoother reference (less report noise carried into r_3d) makes
the held rate go stale more slowly.

``bytes/s`` is setpoints/s x 51 B (one MAVLink 2 SET_ATTITUDE_TARGET); ``x vs pos_20`` is
1300 B/s (SET_POSITION_TARGET_LOCAL_NED, 65 B, at 20 Hz) over it.  The flight over UDP is
benchmarks/compare.py's job; this is where its ``event`` row's configuration comes from.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.tradeoff import RunSpec, aggregate, sweep  # noqa: E402

FLIGHT = str(ROOT / "configs" / "mock_case2.toml")
FRAME_B = 51.0  # SET_ATTITUDE_TARGET, MAVLink 2
POSITION_20_B_S = 65.0 * 20.0  # SET_POSITION_TARGET_LOCAL_NED at 20 Hz
# what configs/mock_case2_lowrate.toml sets, and what configs/mock_case2.toml (the demo) has
PROFILE = {"y": "0.3", "k1_scale": "0.75", "smoother_hz": "0.7"}
FLIGHT_DEFAULT = {"y": "1.3", "k1_scale": "1", "smoother_hz": "1"}
GRID = {"y": ("0.1", "0.3", "0.6", "1.3"), "k1_scale": ("0.5", "0.75", "1"),
        "smoother_hz": ("0.5", "0.7", "1")}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    print(f"configs/mock_case2.toml, reports 20 Hz / 5 mm, dt 10 ms, seeds 0..{args.seeds - 1}")
    points = [dict(zip(GRID, combo)) for combo in itertools.product(*GRID.values())]
    specs = [RunSpec(FLIGHT, tuple(sorted({**p, "dt_s": "0.01"}.items())), seed, 20.0, 0.005,
                     "event") for p in points for seed in range(args.seeds)]
    rows = sorted(aggregate(sweep(specs, workers=args.workers)), key=lambda r: r["setpoints_per_s"])
    print("| y | K_1 scale | smoother Hz | rmse_ep_m | setpoints/s | bytes/s | x vs pos_20 | diverged |")
    print("|---|---|---|---|---|---|---|---|")
    best_rmse = math.inf
    for r in rows:  # sorted by rate: a point is on the front if it beats every cheaper one
        rate, rmse = r["setpoints_per_s"], r["rmse_ep_m"]
        front = "*" if rmse < best_rmse else ""
        best_rmse = min(best_rmse, rmse)
        name = {k: r[k] for k in GRID}
        mark = (" (link profile)" if name == PROFILE else
                " (flight default)" if name == FLIGHT_DEFAULT else "")
        print(f"| {r['y']} | {r['k1_scale']} | {r['smoother_hz']}{mark} | {rmse:.4f}{front} | "
              f"{rate:.2f} | {rate * FRAME_B:.0f} | {POSITION_20_B_S / (rate * FRAME_B):.2f} | "
              f"{r['diverged_runs']}/{r['runs']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
