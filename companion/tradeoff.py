"""``companion tradeoff``: sweep trigger parameters and reference conditions over seeds.

Each point of the grid is one in-process simulation (``companion.sim``), run in parallel over
local processes; the result is a CSV table (one row per run) and a plot of tracking RMSE
against setpoints per second (means over seeds), with periodic streaming at 10 to 250 Hz
on the same flight as reference points.  The paper's own parameters are marked.

A grid is given as ``--grid KEY=V1,V2,...`` (repeatable); keys:

    y, theta_scale (multiplies the config's theta), max_silence_s, thrust_deviation_n,
    k1_scale, k2_scale (multiply the config's K_1, K_2 of (19), (33): the position loop's
    bandwidth, which sets how often a held body rate goes stale), smoother_hz (the reference
    smoother's bandwidth), dt_s (the control and trigger-check period: 0.01 is what
    ``companion run`` does on 100 Hz telemetry), ref_rate, ref_noise, conditioning (none | kalman)
"""

from __future__ import annotations

import csv
import itertools
import math
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from companion.config import Config, ConfigError, load_config, replace_section

GRID_KEYS = ("y", "theta_scale", "max_silence_s", "thrust_deviation_n", "k1_scale", "k2_scale",
             "smoother_hz", "dt_s", "ref_rate", "ref_noise", "conditioning")
DEFAULT_GRID = {"y": ["0.3", "0.8", "1.3", "3", "10", "30"], "thrust_deviation_n": ["0.2", "0.5"]}
BASELINE_HZ = (10.0, 15.0, 20.0, 50.0, 250.0)  # 20 = MAVSDK offboard default; 10-15 show where periodic gets unstable


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One simulation of the sweep: a config file, overrides, reference conditions, a seed."""

    config_path: str
    overrides: tuple[tuple[str, Any], ...]
    seed: int
    ref_rate: float
    ref_noise: float
    label: str  # "event" or "periodic_<hz>"


def parse_grid(items: Iterable[str]) -> dict[str, list[str]]:
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not values:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,...")
        if key not in GRID_KEYS:
            raise ConfigError(f"--grid {item!r}: unknown key {key!r} (known: {', '.join(GRID_KEYS)})")
        grid[key] = values.split(",")
    return grid


def _apply(cfg: Config, overrides: tuple[tuple[str, Any], ...]) -> Config:
    for key, value in overrides:
        if key == "theta_scale":
            th = tuple(float(value) * x for x in cfg.trigger.theta)
            cfg = replace_section(cfg, "trigger", theta=th)
        elif key in ("k1_scale", "k2_scale"):
            name = "k1_1_s" if key == "k1_scale" else "k2_kg_s"
            gains = tuple(float(value) * x for x in getattr(cfg.gains, name))
            cfg = replace_section(cfg, "gains", **{name: gains})
        elif key == "smoother_hz":
            cfg = replace_section(cfg, "conditioning", smoother_hz=float(value))
        elif key == "dt_s":
            cfg = replace_section(cfg, "simulation", dt_s=float(value))
        elif key in ("y", "max_silence_s", "thrust_deviation_n"):
            cfg = replace_section(cfg, "trigger", **{key: float(value)})
        elif key == "conditioning":
            if value not in ("none", "kalman"):
                raise ConfigError(f"--grid conditioning: none or kalman, got {value!r}")
            vs = "observer" if value == "none" else "conditioner"
            cfg = replace_section(cfg, "conditioning", kind=value, velocity_source=vs)
        elif key == "periodic_hz":
            cfg = replace_section(cfg, "trigger", transmit="periodic", periodic_hz=float(value))
    return cfg


def run_point(spec: RunSpec) -> dict[str, Any]:
    """Run one simulation and return its row (picklable: used by local and Dask executors)."""
    from companion.sim.metrics import summarize
    from companion.sim.reference import ReportSettings
    from companion.sim.runner import run

    cfg = _apply(load_config(spec.config_path), spec.overrides)
    res = run(cfg, ReportSettings(spec.ref_rate, spec.ref_noise), seed=spec.seed)
    s = summarize(res, cfg.simulation.settle_s)
    row: dict[str, Any] = {"label": spec.label, "seed": spec.seed, "ref_rate": spec.ref_rate,
                           "ref_noise": spec.ref_noise}
    row.update({k: v for k, v in spec.overrides})
    row.update({k: s[k] for k in ("rmse_ep_m", "max_ep_m", "setpoints_sent", "setpoints_per_s",
                                  "diverged")})
    return row


def build_specs(config_path: str, grid: dict[str, list[str]], seeds: int, ref_rate: float,
                ref_noise: float) -> list[RunSpec]:
    keys = sorted(grid)
    specs = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        ov = tuple(zip(keys, combo))
        rr = float(dict(ov).get("ref_rate", ref_rate))
        rn = float(dict(ov).get("ref_noise", ref_noise))
        ov = tuple((k, v) for k, v in ov if k not in ("ref_rate", "ref_noise"))
        for seed in range(seeds):
            specs.append(RunSpec(config_path, ov, seed, rr, rn, "event"))
    for hz in BASELINE_HZ:
        for seed in range(seeds):
            specs.append(RunSpec(config_path, (("periodic_hz", hz),), seed, ref_rate, ref_noise,
                                 f"periodic_{hz:g}"))
    return specs


def sweep(specs: list[RunSpec], executor: Executor | None = None, workers: int | None = None
          ) -> list[dict[str, Any]]:
    """Run every spec; results in the order of ``specs`` whatever the executor."""
    if executor is not None:
        return list(executor.map(run_point, specs))
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_point, specs))


def sweep_dask(specs: list[RunSpec], address: Any) -> list[dict[str, Any]]:
    """The same sweep on a Dask distributed scheduler: each simulation one task.

    ``address`` is a scheduler address ("tcp://host:8786") or a ``distributed`` cluster object
    (e.g. a ``LocalCluster``).  Results come back in the order of ``specs``.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the installation
        raise ConfigError("--dask needs the 'distributed' package: pip install 'companion[dask]'") from None
    with Client(address) as client:
        futures = client.map(run_point, specs, pure=False)
        return list(client.gather(futures))


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean over seeds of each grid point."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        key = tuple(sorted((k, str(v)) for k, v in r.items() if k not in (
            "seed", "rmse_ep_m", "max_ep_m", "setpoints_sent", "setpoints_per_s", "diverged")))
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if not r["diverged"] and r["rmse_ep_m"] is not None]
        d = dict(key)
        d["runs"] = len(rs)
        d["diverged_runs"] = len(rs) - len(ok)
        d["rmse_ep_m"] = sum(r["rmse_ep_m"] for r in ok) / len(ok) if ok else math.nan
        d["setpoints_per_s"] = sum(r["setpoints_per_s"] for r in ok) / len(ok) if ok else math.nan
        out.append(d)
    return out


def write_outputs(rows: list[dict[str, Any]], points: list[dict[str, Any]], out: Path,
                  paper: dict[str, str], title: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    table = out / "tradeoff_runs.csv"
    keys = sorted({k for r in rows for k in r})
    with table.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    summary = out / "tradeoff_points.csv"
    pkeys = sorted({k for r in points for k in r})
    with summary.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=pkeys)
        w.writeheader()
        w.writerows(points)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ev = [p for p in points if p["label"] == "event" and not math.isnan(p["rmse_ep_m"])]
    ax.scatter([p["setpoints_per_s"] for p in ev], [p["rmse_ep_m"] for p in ev], s=18,
               label="event-triggered (grid)")
    for p in ev:
        short = {"thrust_deviation_n": "dT", "theta_scale": "th", "max_silence_s": "ka",
                 "conditioning": "c"}
        tag = " ".join(f"{short.get(k, k)}={p[k]}" for k in sorted(p) if k in GRID_KEYS and k
                       not in ("ref_rate", "ref_noise"))
        ax.annotate(tag, (p["setpoints_per_s"], p["rmse_ep_m"]), textcoords="offset points",
                    xytext=(3, -9), fontsize=6, color="C0")
    marked = [p for p in ev if paper and all(p.get(k) == v for k, v in paper.items())]
    if marked:
        ax.scatter([p["setpoints_per_s"] for p in marked], [p["rmse_ep_m"] for p in marked],
                   s=120, facecolors="none", edgecolors="red", label="paper's y, theta")
    for p in points:
        if p["label"].startswith("periodic") and not math.isnan(p["rmse_ep_m"]):
            ax.scatter([p["setpoints_per_s"]], [p["rmse_ep_m"]], marker="s", s=40, color="k")
            ax.annotate(p["label"].replace("periodic_", "periodic ") + " Hz",
                        (p["setpoints_per_s"], p["rmse_ep_m"]), textcoords="offset points",
                        xytext=(5, 4), fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("setpoints per second (t >= settle)")
    ax.set_ylabel("tracking RMSE of ||e_p|| (m), mean over seeds")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = out / "tradeoff.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [table, summary, png]
