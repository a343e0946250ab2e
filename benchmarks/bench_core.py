"""Microseconds per controller step, and simulated seconds per wall second of a simulation.

    python benchmarks/bench_core.py [--steps 20000] [--config configs/paper_case2.toml]

The step is timed inside a real closed-loop run (perf_counter_ns around each call), so every
branch the controller takes in flight is exercised; the figure printed is the median.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import load_config, replace_section  # noqa: E402
from companion.sim.runner import run  # noqa: E402


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper_case2.toml"))
    ap.add_argument("--rules", type=int, nargs="*", default=[],
                    help="also time the step with this many fuzzy rules (centres spread on [-2, 2])")
    args = ap.parse_args()
    cfg = load_config(args.config)
    dt = cfg.simulation.dt_s
    duration = args.steps * dt
    times: list[int] = []
    res = run(cfg, seed=1, duration_s=duration, step_ns=times)
    us = sorted(x / 1000.0 for x in times)
    print(f"machine: {machine()}")
    print(f"controller step: median {statistics.median(us):.1f} us, p90 {us[int(0.9 * len(us))]:.1f} us"
          f" over {len(us)} steps ({args.config})")
    print(f"simulate: {res.t_s[-1]:.1f} simulated s in {res.wall_s:.3f} wall s = "
          f"{res.t_s[-1] / res.wall_s:.1f} simulated s per wall s (controller + plant + recording)")
    for n_rules in args.rules:
        centers = tuple(-2.0 + 4.0 * k / (n_rules - 1) for k in range(n_rules))
        c = replace_section(cfg, "fuzzy", centers=centers)
        t_ns: list[int] = []
        run(c, seed=1, duration_s=duration, step_ns=t_ns)
        print(f"controller step with l = {n_rules} rules: median "
              f"{statistics.median(t_ns) / 1000.0:.1f} us")


if __name__ == "__main__":
    main()
