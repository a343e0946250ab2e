"""A 200-run trade-off sweep on a Dask LocalCluster with 1 and with 2 workers, and locally:
identical results, and the wall-time ratio of 2 workers to 1 (issue 8).

    python benchmarks/bench_sweep.py [--runs 200] [--duration 4] [--repeats 2]

The cluster sizes are timed in the order 1, 2, 2, 1, ... (``--repeats`` of each) so a drift of
the machine's load during the run hits both alike; the ratio is of the medians.  Cluster start-up
is outside the timed span; the workers' first imports are inside it (a user pays them too).

Last, one run is timed from inside the task (``--probe`` runs) in a plain process and in each
cluster: on this machine a lone Dask worker runs the same simulation markedly slower than each
of two (its process also burns CPU outside the task: the worker's own threads, we believe), so
the 2/1 ratio can come out below the ideal 1/2 of two cores.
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

from companion.tradeoff import RunSpec, run_point, sweep, sweep_dask  # noqa: E402


def specs_for(config: str, runs: int) -> list[RunSpec]:
    ys = ["0.3", "0.8", "1.3", "3", "10"]
    out = []
    for k in range(runs):
        out.append(RunSpec(config, (("y", ys[k % len(ys)]),), k // len(ys), 20.0, 0.005, "event"))
    return out


def timed_point(spec: RunSpec) -> float:
    """One run, timed from inside the task (wall s): what the task itself costs where it runs."""
    t0 = time.perf_counter()
    run_point(spec)
    return time.perf_counter() - t0


def per_task_s(specs: list[RunSpec], n: int) -> float:
    """Mean of ``timed_point`` over ``specs`` on a fresh ``n``-worker LocalCluster."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.gather(client.map(timed_point, specs[:2 * n], pure=False))  # imports, caches
        return statistics.mean(client.gather(client.map(timed_point, specs, pure=False)))


def main() -> int:
    from distributed import LocalCluster

    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2, help="timings of each cluster size")
    ap.add_argument("--probe", type=int, default=40, help="runs timed from inside the task")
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
    # Why the ratio can fall below 1/2: the time one run takes, measured inside the task
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "sweep.toml"
        cfg.write_text(src)
        probe = specs_for(str(cfg), args.probe)
        timed_point(probe[0])
        in_main = statistics.mean(timed_point(sp) for sp in probe)
        inside = {n: per_task_s(probe, n) for n in (1, 2)}
    print(f"one run timed inside the task, mean of {args.probe}: plain process {in_main:.3f} s; "
          f"in the 1-worker cluster {inside[1]:.3f} s; in the 2-worker cluster {inside[2]:.3f} s")
    print(f"results identical (local, 1 worker, 2 workers): {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
