"""Issue 13's tracking figures: the controller across a delay in process, and the judged demos.

    python benchmarks/link_delay.py [--seeds 0 1 2 3] [--links wifi,lte,delay100,sik57600,...]
                                    [--duration 20] [--no-demos] [--json]

1. In process (``companion.sim.runner.run``, 20 Hz target reports with 5 mm noise): every
   command waits ``d`` on its way to the vehicle (``uplink_delay_s``), d = 0 / 10 / 20 / 30 / 50
   / 100 ms.  ``case2``: configs/mock_case2.toml (Table II's gains) without a predictor, the
   flight of before issue 13; ``case2+smith``: the same with the Smith predictor over d
   (``[predictor] kind = "smith"``, ``vehicle.rate_delay_s = d``); ``radio+smith``: the radio
   config's gains (configs/mock_case2_radio.toml: 0.75 x K_1, K_eta 10, no rate lead) with the
   predictor over d (in process there is no link clock: ``link_delay = "none"``, no bridge).
   The controller at the config's own 1 kHz (``simulation.dt_s``, as the issue measured it) and
   at 100 Hz (``companion run``'s rate: one step per 100 Hz state sample).  RMSE of ||p - p_d||
   against the true (40) over t >= 5 s and setpoints per second, per seed.  The issue's bars:
   50 ms <= 0.05 m, 100 ms <= 0.10 m.
2. The judged commands, real processes: ``companion demo --link NAME --json --duration D
   --seed S`` for each profile (mock + ``companion link-emulator`` + companion, no
   ``--config``: the demo's own flight for that link), its summary's ``rmse_true_ep_m`` (true
   vehicle vs true target), ``landed``, ``offboard_failsafes``, ``link_share``, bytes each way,
   ``link_delay_ms`` (the companion's estimate) and setpoints per second, against the issue's
   bars (sik57600: <= 0.05 m, share <= 0.6, no failsafe, landed; delay100: <= 0.10 m;
   sik57600_lossy: <= 0.08 m, no failsafe).  Real time: each flight takes its wall seconds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DELAYS_S = (0.0, 0.01, 0.02, 0.03, 0.05, 0.10)
CONTROL_HZ = (1000.0, 100.0)  # the config's own dt, and companion run's 100 Hz state
IN_PROCESS_BARS_M = {0.05: 0.05, 0.10: 0.10}  # issue 13: one-way delay -> RMSE bar, m
DEMO_LINKS = ("wifi", "lte", "delay100", "sik57600", "sik57600_lossy")
DEMO_BARS = {  # profile -> (rmse_true_ep_m bar m, share bar or None)
    "sik57600": (0.05, 0.6), "delay100": (0.10, None), "sik57600_lossy": (0.08, None)}
SETTLE_S = 5.0
DURATION_S = 15.0  # in-process flights, s


VARIANTS = ("case2", "case2+smith", "radio+smith")  # see the module docstring


def in_process(delay_s: float, variant: str, seed: int, control_hz: float) -> dict[str, Any]:
    from companion.config import load_config, replace_section
    from companion.sim.metrics import summarize
    from companion.sim.reference import ReportSettings
    from companion.sim.runner import run

    name = "mock_case2_radio.toml" if variant.startswith("radio") else "mock_case2.toml"
    cfg = load_config(ROOT / "configs" / name)
    cfg = replace_section(cfg, "simulation", dt_s=1.0 / control_hz)
    if variant.endswith("smith"):
        cfg = replace_section(cfg, "vehicle", rate_delay_s=delay_s)
        cfg = replace_section(cfg, "predictor", kind="smith", link_delay="none", bridge_hz=0.0)
    res = run(cfg, ReportSettings(20.0, 0.005), seed=seed, uplink_delay_s=delay_s,
              duration_s=DURATION_S)
    s = summarize(res, SETTLE_S)
    return {"rmse_ep_m": s.get("rmse_ep_m"), "setpoints_per_s": s.get("setpoints_per_s"),
            "diverged": bool(res.diverged)}


def demo(link: str, duration_s: float, seed: int, log_dir: Path) -> dict[str, Any]:
    """``companion demo --link LINK --json`` as a user runs it; its summary (or why none)."""
    argv = [sys.executable, "-m", "companion", "demo", "--link", link, "--json", "--duration",
            f"{duration_s:g}", "--seed", str(seed), "--log", str(log_dir)]
    t0 = time.monotonic()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600, cwd=str(ROOT))
    wall = time.monotonic() - t0
    try:
        s = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"error": f"no JSON (rc {proc.returncode}): {proc.stderr.strip()[-300:]}",
                "wall_s": wall}
    keep = ("rmse_true_ep_m", "landed", "offboard_failsafes", "link_share", "uplink_bytes_per_s",
            "downlink_bytes_per_s", "link_delay_ms", "setpoints_per_s", "reason")
    return {**{k: s.get(k) for k in keep}, "rc": proc.returncode, "wall_s": wall}


def verdict(link: str, r: dict[str, Any]) -> str:
    bar = DEMO_BARS.get(link)
    if bar is None:
        return "-"
    rmse, share = r.get("rmse_true_ep_m"), r.get("link_share")
    ok = (isinstance(rmse, float) and rmse <= bar[0] and r.get("landed") is True
          and not r.get("offboard_failsafes"))
    if bar[1] is not None:
        ok = ok and isinstance(share, float) and share <= bar[1]
    return ("met" if ok else "NOT met") + f" (<= {bar[0]:g} m" + (
        f", share <= {bar[1]:g}" if bar[1] is not None else "") + ")"


def _f(x: Any, spec: str) -> str:
    return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) else "-"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3],
                    help="in-process seeds")
    ap.add_argument("--links", default=",".join(DEMO_LINKS), help="profiles for the demos")
    ap.add_argument("--duration", type=float, default=20.0, help="demo tracking time, s")
    ap.add_argument("--demo-seed", type=int, default=1, help="demo --seed (mock and radio)")
    ap.add_argument("--no-demos", action="store_true", help="only the in-process part")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of tables")
    args = ap.parse_args(argv)
    rows = [{"delay_ms": d * 1e3, "variant": var, "seed": seed, "control_hz": hz,
             **in_process(d, var, seed, hz)}
            for hz in CONTROL_HZ for d in DELAYS_S for var in VARIANTS for seed in args.seeds]
    demos: dict[str, Any] = {}
    if not args.no_demos:
        with tempfile.TemporaryDirectory(prefix="link-delay-") as tmp:
            for link in [x.strip() for x in args.links.split(",") if x.strip()]:
                print(f"companion demo --link {link} ...", file=sys.stderr, flush=True)
                demos[link] = demo(link, args.duration, args.demo_seed, Path(tmp))
                demos[link]["verdict"] = verdict(link, demos[link])
    if args.json:
        print(json.dumps({"in_process": rows, "demos": demos}, indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    con = Console(width=200)
    t = Table(title=f"In process: configs/mock_case2.toml, 20 Hz reports + 5 mm, "
                    f"{DURATION_S:g} s flights, every command late by the delay; RMSE over "
                    f"t >= {SETTLE_S:g} s vs the true (40), setpoints per s")
    for col in ("control", "one-way delay", "gains + predictor",
                *(f"seed {s}" for s in args.seeds), "bar"):
        t.add_column(col, justify="right")
    for hz in CONTROL_HZ:
        for d in DELAYS_S:
            for var in VARIANTS:
                cells = []
                for seed in args.seeds:
                    r = next(x for x in rows if x["delay_ms"] == d * 1e3 and x["seed"] == seed
                             and x["variant"] == var and x["control_hz"] == hz)
                    cells.append(f"{_f(r['rmse_ep_m'], '.3f')} m, "
                                 f"{_f(r['setpoints_per_s'], '.0f')}/s"
                                 + (" (diverged)" if r["diverged"] else ""))
                bar = IN_PROCESS_BARS_M.get(d)
                t.add_row(f"{hz:g} Hz", f"{d * 1e3:g} ms", var, *cells,
                          f"<= {bar:g} m" if bar is not None and var != "case2" else "")
    con.print(t)
    if demos:
        t = Table(title=f"companion demo --link NAME --json --duration {args.duration:g} --seed "
                        f"{args.demo_seed} (real processes; rmse_true_ep_m: true vehicle vs true "
                        "target)")
        for col in ("link", "rmse_true_ep_m", "landed", "failsafes", "link share", "up B/s",
                    "down B/s", "link delay median / p95", "setpoints/s", "issue 13", "end"):
            t.add_column(col, justify="left" if col in ("link", "end", "issue 13") else "right")
        for link, r in demos.items():
            ld = r.get("link_delay_ms") or {}
            t.add_row(link, _f(r.get("rmse_true_ep_m"), ".3f"), str(r.get("landed")),
                      str(r.get("offboard_failsafes")), _f(r.get("link_share"), ".2f"),
                      _f(r.get("uplink_bytes_per_s"), ".0f"), _f(r.get("downlink_bytes_per_s"), ".0f"),
                      f"{_f(ld.get('median'), '.0f')} / {_f(ld.get('p95'), '.0f')} ms",
                      _f(r.get("setpoints_per_s"), ".1f"), r["verdict"],
                      str(r.get("reason") or r.get("error")))
        con.print(t)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
