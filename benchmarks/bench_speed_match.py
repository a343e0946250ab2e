"""The highest mock ``--speed`` at which the closed loop over UDP still matches its in-process
result (issue 8).

    python benchmarks/bench_speed_match.py [--speeds 1 2 4 8 16] [--duration 20] [--seeds 5]

In-process: ``companion.sim`` with the demo's flight config (configs/mock_case2.toml), 20 Hz /
5 mm target reports and 10 ms control steps (what ``companion run`` does on 100 Hz telemetry),
``--seeds`` seeds: the spread of tracking RMSE and setpoint rate that plant noise alone gives.

Over UDP: ``companion demo``'s flight (``companion.demo.run_demo``: a real sitl-mock process, the
companion's asyncio app, loopback UDP) at each ``--speed``; RMSE of the true vehicle against the
true target after the settle time, setpoints per second while tracking.

A flight *matches* when it landed with no offboard failsafe, its RMSE is at most 1.25x the
largest in-process RMSE and its rate lies within [0.8 x smallest, 1.2 x largest] in-process rate;
a speed matches when all its ``--flights`` flights (mock seeds ``--seed``, ``--seed`` + 1, ...)
do.  The answer is the highest speed such that it and every lower speed tried match.  The mock's
clock slips (simulated time it gave up after host stalls, ``--max-catch-up``) are shown: a
stalled host slows the simulation rather than flying the vehicle blind.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config, replace_section  # noqa: E402
from companion.demo import DEMO_CONFIG, TARGET_NOISE_M, TARGET_RATE_HZ  # noqa: E402

RMSE_FACTOR = 1.25
RATE_BAND = (0.8, 1.2)


def in_process(seeds: int) -> tuple[list[float], list[float]]:
    from companion.sim.metrics import summarize
    from companion.sim.reference import ReportSettings
    from companion.sim.runner import run

    cfg = replace_section(load_config(DEMO_CONFIG), "simulation", dt_s=0.01)
    rmse, rate = [], []
    for seed in range(seeds):
        s = summarize(run(cfg, ReportSettings(TARGET_RATE_HZ, TARGET_NOISE_M), seed=seed),
                      cfg.simulation.settle_s)
        rmse.append(s["rmse_ep_m"])
        rate.append(s["setpoints_per_s"])
    return rmse, rate


def main() -> int:
    from companion.demo import run_demo

    ap = argparse.ArgumentParser()
    ap.add_argument("--speeds", type=float, nargs="+", default=[1, 2, 4, 8, 16])
    ap.add_argument("--duration", type=float, default=20.0, help="tracking time per flight, s")
    ap.add_argument("--seeds", type=int, default=5, help="in-process seeds")
    ap.add_argument("--seed", type=int, default=1, help="the mock's seed of the first flight")
    ap.add_argument("--flights", type=int, default=2,
                    help="flights per speed (mock seeds --seed, --seed + 1, ...); all must match")
    args = ap.parse_args()
    rmse, rate = in_process(args.seeds)
    rmse_max = RMSE_FACTOR * max(rmse)
    lo, hi = RATE_BAND[0] * min(rate), RATE_BAND[1] * max(rate)
    print(f"in-process, {args.seeds} seeds: rmse {min(rmse):.4f}..{max(rmse):.4f} m "
          f"(mean {statistics.mean(rmse):.4f}), setpoints/s {min(rate):.2f}..{max(rate):.2f}; "
          f"match: rmse <= {rmse_max:.4f} m, rate in [{lo:.2f}, {hi:.2f}]")
    print("| --speed | mock seed | wall s | landed, failsafes | rmse_true_ep_m | setpoints/s | "
          "clock slips (s) | match |")
    print("|---|---|---|---|---|---|---|---|")
    highest = None
    broken = False
    with tempfile.TemporaryDirectory() as tmp:
        for speed in sorted(args.speeds):
            all_match = True
            for k in range(args.flights):
                t0 = time.monotonic()
                s, ok = run_demo(args.duration, speed, Path(tmp) / f"s{speed:g}-{k}", False,
                                 seed=args.seed + k)
                wall = time.monotonic() - t0
                r, sp = s.get("rmse_true_ep_m"), s.get("setpoints_per_s")
                fs = s.get("offboard_failsafes")
                mc = s.get("mock_counters") or {}
                match = (bool(ok) and fs == 0 and r is not None and sp is not None
                         and r <= rmse_max and lo <= sp <= hi)
                all_match = all_match and match
                slips = f"{mc.get('clock_slips', '?')} ({mc.get('clock_slip_s', float('nan')):.2f})"
                print(f"| {speed:g} | {args.seed + k} | {wall:.0f} | {bool(ok)}, {fs} | "
                      f"{'-' if r is None else f'{r:.4f}'} | {'-' if sp is None else f'{sp:.2f}'} | "
                      f"{slips} | {'yes' if match else 'no'} |", flush=True)
            if all_match and not broken:
                highest = speed
            broken = broken or not all_match
    print(f"highest --speed that matches the in-process result (and every lower one): "
          f"{'none' if highest is None else f'{highest:g}'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
