"""``companion tradeoff``: sweep trigger parameters and reference conditions over seeds.

Each point of the grid is one in-process simulation (``companion.sim``), run in parallel over
local processes or on a Dask scheduler; the result is a CSV table (one row per run), a table of
the grid points (means over seeds) on stdout, and a plot of tracking RMSE against setpoints per
second, with periodic streaming at 10 to 250 Hz on the same flight as reference points.  The
paper's own parameters are marked.

A grid is given as ``--grid KEY=V1,V2,...`` (repeatable); the keys and what each expects are
:data:`GRID_KEYS` (``companion tradeoff --help`` lists them).

A run that *lost the target* counts as diverged and is left out of the means (see
:func:`lost_target`): not only a run whose error blew up (non-finite, beyond 1 km), but one
that tracks no better than a vehicle parked at the centre of the reference.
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


@dataclass(frozen=True, slots=True)
class GridKey:
    """One axis of ``--grid``: what its values must be, and what it changes."""

    expects: str  # "positive", "nonneg", "below_1" (0 < v < 1) or "a|b" (one of these words)
    help: str

    def check(self, key: str, value: str) -> str:
        """``value`` if it is valid for ``key``; else ConfigError naming the key and what it expects."""
        if "|" in self.expects:
            words = self.expects.split("|")
            if value not in words:
                raise ConfigError(f"--grid {key}: expected one of {', '.join(words)}, got {value!r}")
            return value
        want = {"positive": "a number > 0", "nonneg": "a number >= 0",
                "below_1": "a number in (0, 1)"}[self.expects]
        try:
            x = float(value)
        except ValueError:
            x = math.nan
        ok = math.isfinite(x) and {"positive": x > 0, "nonneg": x >= 0,
                                   "below_1": 0 < x < 1}[self.expects]
        if not ok:
            raise ConfigError(f"--grid {key}: expected {want} ({self.help}), got {value!r}")
        return value


GRID_KEYS: dict[str, GridKey] = {
    "y": GridKey("positive", "y of the trigger rule (36); larger y, smaller threshold, more setpoints"),
    "theta_scale": GridKey("nonneg", "multiplies the config's vartheta_1..3 of (36)"),
    "max_silence_s": GridKey("below_1", "keep-alive bound, s, below PX4's COM_OF_LOSS_T = 1 s"),
    "thrust_deviation_n": GridKey("nonneg", "also send when |T - T_held| >= this, N; 0 = off"),
    "k1_scale": GridKey("positive", "multiplies K_1 of (19): the position loop's bandwidth"),
    "k2_scale": GridKey("positive", "multiplies K_2 of (33)"),
    "smoother_hz": GridKey("positive", "the reference smoother's bandwidth, Hz"),
    "dt_s": GridKey("positive", "control and trigger-check period, s (0.01: run on 100 Hz telemetry)"),
    "ref_rate": GridKey("nonneg", "target report rate, Hz; 0 = ideal, continuous reference"),
    "ref_noise": GridKey("nonneg", "target report noise std, m"),
    "conditioning": GridKey("none|kalman", "raw reports to the observer (20), or the Kalman "
                            "conditioner"),
}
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


def grid_help() -> str:
    """One line per grid key (name, what it takes, what it changes), for ``--help``."""
    want = {"positive": "> 0", "nonneg": ">= 0", "below_1": "in (0, 1)"}
    width = max(len(k) for k in GRID_KEYS)
    lines = [f"  {k.ljust(width)}  {want.get(g.expects, g.expects.replace('|', ' | '))}: {g.help}"
             for k, g in GRID_KEYS.items()]
    default = " ".join(f"{k}={','.join(v)}" for k, v in DEFAULT_GRID.items())
    return "\n".join(["grid keys (--grid KEY=V1,V2,..., repeatable; every combination is run):",
                      *lines, f"without --grid: {default}"])


def parse_grid(items: Iterable[str]) -> dict[str, list[str]]:
    """``["y=0.3,1.3", ...]`` -> ``{"y": ["0.3", "1.3"]}``, every value checked against its key.

    Refused with a one-line ConfigError that names the key and what it expects: an unknown key,
    a key given twice, a value that is not what the key takes (``y=abc``, ``y=-1``).
    """
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not values:
            raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,...")
        if key not in GRID_KEYS:
            raise ConfigError(f"--grid {item!r}: unknown key {key!r} (known: {', '.join(GRID_KEYS)})")
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice; list all values in one KEY=V1,V2,...")
        grid[key] = [GRID_KEYS[key].check(key, v.strip()) for v in values.split(",")]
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


# A run "lost the target" when its error after settling is large against the reference's own
# spread (the RMS distance of p_d from its mean: the error of a vehicle parked at the centre of
# the pattern, 1.06 m for (40)): RMSE above half of it, or a peak above twice it.  The spread
# has a floor so that a (nearly) still target still gets a finite bar.
LOST_RMSE_FRACTION = 0.5
LOST_MAX_FRACTION = 2.0
SPREAD_FLOOR_M = 0.5


LOST_RULE = (f"RMSE > {LOST_RMSE_FRACTION:g} x or max > {LOST_MAX_FRACTION:g} x the reference's "
             f"RMS spread about its mean, at least {SPREAD_FLOOR_M:g} m")


def reference_spread_m(t_s: Any, p_d_ned_m: Any, settle_s: float) -> float:
    """RMS of ||p_d - mean(p_d)|| over t >= settle_s, m; p_d_ned_m of shape (n, 3)."""
    import numpy as np

    after = np.asarray(t_s) >= settle_s - 1e-9
    pd = np.asarray(p_d_ned_m, dtype=float)[after]
    if pd.size == 0 or not np.isfinite(pd).all():
        return math.nan
    return float(np.sqrt(np.mean(np.sum((pd - pd.mean(axis=0)) ** 2, axis=1))))


def lost_target(rmse_ep_m: float | None, max_ep_m: float | None, spread_m: float) -> bool:
    """True when a run did not track: no finite error, RMSE > LOST_RMSE_FRACTION x spread, or
    max > LOST_MAX_FRACTION x spread (spread = max(reference spread, SPREAD_FLOOR_M)).

    Why relative to the reference: "lost" means doing no better than not following at all,
    and what that costs scales with how far the target moves; the simulator's own stop
    (non-finite or > 1 km) only catches runs that blew up.
    """
    if rmse_ep_m is None or max_ep_m is None or not (math.isfinite(rmse_ep_m)
                                                     and math.isfinite(max_ep_m)):
        return True
    bar = max(spread_m, SPREAD_FLOOR_M) if math.isfinite(spread_m) else SPREAD_FLOOR_M
    return rmse_ep_m > LOST_RMSE_FRACTION * bar or max_ep_m > LOST_MAX_FRACTION * bar


def run_point(spec: RunSpec) -> dict[str, Any]:
    """Run one simulation and return its row (picklable: used by local and Dask executors).

    ``diverged`` is True when the simulation blew up or the run lost the target
    (:func:`lost_target`); ``lost_target`` and ``ref_spread_m`` say which and against what.
    """
    from companion.sim.metrics import summarize
    from companion.sim.reference import ReportSettings
    from companion.sim.runner import run

    cfg = _apply(load_config(spec.config_path), spec.overrides)
    res = run(cfg, ReportSettings(spec.ref_rate, spec.ref_noise), seed=spec.seed)
    settle_s = cfg.simulation.settle_s
    s = summarize(res, settle_s)
    spread = reference_spread_m(res.t_s, res.p_d_ned_m, settle_s)
    lost = lost_target(s["rmse_ep_m"], s["max_ep_m"], spread)
    row: dict[str, Any] = {"label": spec.label, "seed": spec.seed, "ref_rate": spec.ref_rate,
                           "ref_noise": spec.ref_noise}
    row.update({k: v for k, v in spec.overrides})
    row.update({k: s[k] for k in ("rmse_ep_m", "max_ep_m", "setpoints_sent", "setpoints_per_s")})
    row.update({"ref_spread_m": spread, "lost_target": lost, "diverged": bool(s["diverged"]) or lost})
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


def check_specs(specs: list[RunSpec]) -> None:
    """Apply every distinct grid point to its config here, before any worker starts: a value
    the config cannot take is one ConfigError now, not a traceback from a worker later."""
    configs: dict[str, Config] = {}
    for spec in {(s.config_path, s.overrides): s for s in specs}.values():
        if spec.config_path not in configs:
            configs[spec.config_path] = load_config(spec.config_path)
        _apply(configs[spec.config_path], spec.overrides)


def sweep(specs: list[RunSpec], executor: Executor | None = None, workers: int | None = None
          ) -> list[dict[str, Any]]:
    """Run every spec; results in the order of ``specs`` whatever the executor."""
    if executor is not None:
        return list(executor.map(run_point, specs))
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_point, specs))


class SweepError(RuntimeError):
    """The sweep could not run (no Dask scheduler, scheduler lost); the message is one line."""


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def sweep_dask(specs: list[RunSpec], address: Any, timeout_s: float = 10.0) -> list[dict[str, Any]]:
    """The same sweep on a Dask distributed scheduler: each simulation one task.

    ``address`` is a scheduler address ("tcp://host:8786") or a ``distributed`` cluster object
    (e.g. a ``LocalCluster``).  Results come back in the order of ``specs``.  No scheduler at
    ``address`` within ``timeout_s`` (or a bad address, or the scheduler lost mid-sweep) is a
    :class:`SweepError` with one line; an error inside a simulation is raised as it is.
    """
    import asyncio
    import concurrent.futures

    if isinstance(address, str) and not address.strip():
        raise ConfigError("--dask: empty scheduler address (expected e.g. tcp://127.0.0.1:8786)")
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the installation
        raise ConfigError("--dask needs the 'distributed' package: pip install 'companion[dask]'") from None
    try:
        client = Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--dask {address}: no Dask scheduler reached ({_first_line(exc)}); start "
                         "one with `dask scheduler` (and `dask worker ADDRESS`) or run without "
                         "--dask") from None
    lost = (OSError, TimeoutError, asyncio.CancelledError, concurrent.futures.CancelledError)
    with client:
        try:
            futures = client.map(run_point, specs, pure=False)
            return list(client.gather(futures))
        except lost as exc:
            raise SweepError(f"--dask {address}: lost the Dask scheduler during the sweep "
                             f"({_first_line(exc) or type(exc).__name__})") from None


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean over seeds of each grid point."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        key = tuple(sorted((k, str(v)) for k, v in r.items() if k not in (
            "seed", "rmse_ep_m", "max_ep_m", "setpoints_sent", "setpoints_per_s", "diverged",
            "lost_target", "ref_spread_m")))
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if not r["diverged"] and r["rmse_ep_m"] is not None]
        d = dict(key)
        d["runs"] = len(rs)
        d["diverged_runs"] = len(rs) - len(ok)
        d["rmse_ep_m"] = sum(r["rmse_ep_m"] for r in ok) / len(ok) if ok else math.nan
        d["setpoints_per_s"] = sum(r["setpoints_per_s"] for r in ok) / len(ok) if ok else math.nan
        fin = [r for r in rs if r["rmse_ep_m"] is not None and math.isfinite(r["rmse_ep_m"])
               and r["setpoints_per_s"] is not None]
        # every run, lost ones included (the plot shows a wholly lost point where it landed)
        d["rmse_all_runs_m"] = sum(r["rmse_ep_m"] for r in fin) / len(fin) if fin else math.nan
        d["setpoints_per_s_all_runs"] = (sum(r["setpoints_per_s"] for r in fin) / len(fin)
                                         if fin else math.nan)
        out.append(d)
    return out


def json_safe(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The points with NaN (a point whose every run was lost) as None: strict JSON has no NaN."""
    return [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in p.items()}
            for p in points]


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.inf


def _sorted_points(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Event points by their grid values, then the periodic baselines by rate."""
    keys = [k for k in GRID_KEYS if any(k in p for p in points)]
    return sorted(points, key=lambda p: (p["label"] != "event", _num(p.get("periodic_hz")),
                                         tuple((_num(p.get(k)), str(p.get(k))) for k in keys)))


def format_table(points: list[dict[str, Any]]) -> str:
    """The grid points (means over seeds) as a plain aligned text table, one row per point.

    Columns: the method, every grid key the points carry, runs, how many lost the target (left
    out of the means), mean RMSE of ||e_p|| and mean setpoints per second after settling.
    """
    keys = [k for k in GRID_KEYS if any(k in p for p in points)]

    def fmt(v: Any, spec: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)

    head = ["method", *keys, "runs", "lost", "rmse_ep_m", "setpoints/s"]
    body = []
    for p in _sorted_points(points):
        method = p["label"] if p["label"] == "event" else \
            p["label"].replace("periodic_", "periodic ") + " Hz"
        body.append([method, *(str(p.get(k, "-")) for k in keys), str(p["runs"]),
                     str(p["diverged_runs"]), fmt(p["rmse_ep_m"], ".4f"),
                     fmt(p["setpoints_per_s"], ".1f")])
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    left = 1 + len(keys)  # text columns left-aligned, figures right-aligned

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return "\n".join([line(head), line(["-" * w for w in widths]), *(line(r) for r in body)])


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

    from companion.tradeoff_plot import write_tradeoff_figure

    png = write_tradeoff_figure(points, out / "tradeoff.png", paper, title, tuple(GRID_KEYS))
    return [table, summary, png]
