"""A 200-run trade-off sweep on a Dask LocalCluster with 1 and with 2 workers, and locally:
identical results, and the wall-time ratio of 2 workers to 1 (issue 8).

    python benchmarks/bench_sweep.py [--runs 200] [--duration 4] [--repeats 2]

The cluster sizes are timed in the order 1, 2, 2, 1, ... (``--repeats`` of each) so a drift of
the machine's load during the run hits both alike; the ratio is of the medians.  Cluster start-up
is outside the timed span; the workers' first imports are inside it (a user pays them too).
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

from companion.tradeoff import RunSpec, sweep, sweep_dask  # noqa: E402


def specs_for(config: str, runs: int) -> list[RunSpec]:
    ys = ["0.3", "0.8", "1.3", "3", "10"]
    out = []
    for k in range(runs):
        out.append(RunSpec(config, (("y", ys[k % len(ys)]),), k // len(ys), 20.0, 0.005, "event"))
    return out


def main() -> int:
    from distributed import LocalCluster

    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2, help="timings of each cluster size")
    args = ap.parse_args()
    src = (ROOT / "configs" / "mock_case2.toml").read_text()
    src = src.replace("duration_s = 20.0", f"duration_s = {args.duration}")
    src = src.replace("settle_s = 5.0", "settle_s = 1.0")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "sweep.toml"
        cfg.write_text(src)
        specs = specs_for(str(cfg), args.runs)
        t0 = time.perf_counter()
        local = sweep(specs, workers=2)
        t_local = time.perf_counter() - t0
        walls: dict[int, list[float]] = {1: [], 2: []}
        same = True
        order = [n for k in range(args.repeats) for n in ((1, 2) if k % 2 == 0 else (2, 1))]
        for n in order:
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                t0 = time.perf_counter()
                result = sweep_dask(specs, cluster)
                walls[n].append(time.perf_counter() - t0)
            same = same and result == local
    med = {n: statistics.median(w) for n, w in walls.items()}
    print(f"{args.runs} runs of {args.duration:g} simulated s each")
    print(f"local processes (2): {t_local:.1f} s wall")
    for n in (1, 2):
        print(f"Dask LocalCluster {n} worker(s): " + ", ".join(f"{w:.1f}" for w in walls[n])
              + f" s (order {order}); median {med[n]:.1f} s")
    print(f"ratio 2 workers / 1 worker (medians) = {med[2] / med[1]:.2f}")
    print(f"results identical (local, 1 worker, 2 workers): {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
