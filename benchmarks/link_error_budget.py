"""What each property of a radio link costs the tracking, one property at a time (issue 13).

    python benchmarks/link_error_budget.py [--profile sik57600] [--seeds 1 2 3 4]
                                           [--duration 15] [--jobs 2] [--rows ...] [--json]

One flight config (the one ``companion demo --link PROFILE`` flies without ``--config``) is
flown in virtual time (companion/sim/linked.py: the mock, the emulated radio and the companion
in one process, the demo's bytes and code) through a ladder of links built from the profile:

  ideal     no delay, no jitter, no loss, no capacity limit (the plan's state at its ceiling;
            a config's own [link] capacity_bytes_s is widened too on these four rows)
  delay     + the profile's mean one-way delay, fixed (latency + jitter / 2 each way)
  jitter    + its jitter instead (latency + U(0, jitter), in order, as the profile draws it)
  loss      + its random and burst loss
  profile   + its capacity: the profile itself (the downlink plan thins the state to fit)
  no_noise  the profile, with the target's reports free of noise (the demo's: 5 mm)
  no_dist   the profile, with the mock's disturbance (41) off
  neither   the profile, noise-free target and no disturbance

Each row is the same seeds; the columns are medians over them (landed flights only):
rmse_true (true vehicle against true target, ``companion demo``'s ``rmse_true_ep_m``), split
into the reference's own error against the true target and the true vehicle's error against
that reference (companion/flightlog/reference_split.py), setpoints per second while tracking,
the plan's state rate and the share of the link used.  A row's step from the row above is
what that property costs; the ``no_*`` rows say what the target's noise and the disturbance
cost on the full profile.  Measured in virtual time, so reproducible from the seeds; the
demo over real processes stays the judge (benchmarks/link_delay.py).  Queue profiles only
(``[link] air = "queue"``): a TDM profile's waits come from its schedule, not from
latency and jitter that could be peeled off one by one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from compare_table import fmt  # noqa: E402 - benchmarks/ on sys.path (this script's folder)

from companion.config import ConfigError  # noqa: E402
from companion.linkemu.profile import LinkProfile, load_profile, resolve_profile_path  # noqa: E402

ROWS = ("ideal", "delay", "jitter", "loss", "profile", "no_noise", "no_dist", "neither")
ROW_TEXT = {
    "ideal": "no delay, jitter, loss or capacity limit",
    "delay": "+ mean delay, fixed",
    "jitter": "+ jitter (the profile's draw)",
    "loss": "+ loss (random and burst)",
    "profile": "+ capacity: the profile",
    "no_noise": "profile, noise-free target",
    "no_dist": "profile, no disturbance (41)",
    "neither": "profile, neither",
}
WIDE_BYTES_S = 1_000_000.0  # "no capacity limit" that still gets a plan (state at its ceiling)
NO_LOSS = {"loss": 0.0, "burst_p_enter": 0.0, "burst_loss_good": 0.0, "burst_loss_bad": 0.0}


def _direction(latency_ms: float, jitter_ms: float, lossless: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"latency_ms": latency_ms, "jitter_ms": jitter_ms}
    if lossless:
        out.update(NO_LOSS)
    return out


def variant_tables(profile: LinkProfile, row: str) -> dict[str, dict[str, Any]] | None:
    """The overrides of ``row`` on top of the profile (None: the profile as it is)."""
    if row not in ("ideal", "delay", "jitter", "loss"):
        return None
    tables: dict[str, dict[str, Any]] = {
        "link": {"capacity_bytes_s": WIDE_BYTES_S, "autopilot_data_rate_bytes_s": 0.0}}
    for name in ("uplink", "downlink"):
        d = getattr(profile, name)
        if row == "ideal":
            tables[name] = _direction(0.0, 0.0, True)
        elif row == "delay":
            tables[name] = _direction(d.latency_ms + d.jitter_ms / 2.0, 0.0, True)
        elif row == "jitter":
            tables[name] = _direction(d.latency_ms, d.jitter_ms, True)
        else:
            tables[name] = {}
    return tables


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v))
    return json.dumps(str(v))


def write_variant(base_path: Path, row: str, tables: dict[str, dict[str, Any]],
                  folder: Path) -> Path:
    """A profile file ``extends``-ing the base with the row's overrides."""
    lines = [f"extends = {json.dumps(str(base_path.resolve()))}", ""]
    for table, values in tables.items():
        lines.append(f"[{table}]")
        if table == "link":
            lines.append(f"description = {json.dumps('error budget row ' + row)}")
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
        lines.append("")
    path = folder / f"budget_{row}.toml"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _fly(job: dict[str, Any]) -> dict[str, Any]:
    """One virtual flight (in a worker process); the figures the table needs."""
    from companion.config import load_config, replace_section
    from companion.demo import TARGET_NOISE_M
    from companion.sim.linked import fly_linked

    cfg = load_config(Path(job["config"]))
    if job["wide"] and cfg.link.capacity_bytes_s > 0:  # a config's own capacity (a real radio's)
        cfg = replace_section(cfg, "link", capacity_bytes_s=WIDE_BYTES_S)
    summary, ok = fly_linked(
        job["link"], cfg=cfg, duration_s=job["duration_s"], seed=job["seed"],
        log_dir=Path(job["log_dir"]), stem="budget", target_message=job["target_message"],
        mock_config=Path(job["mock_config"]) if job["mock_config"] else None,
        target_noise_m=0.0 if job["noise_free"] else TARGET_NOISE_M,
        disturbance=False if job["no_disturbance"] else None)
    plan = summary.get("downlink_plan") or {}
    emu = summary.get("link_emulator") or {}
    return {
        "row": job["row"], "seed": job["seed"], "ok": ok,
        "landed": bool(summary.get("landed")) and not summary.get("safety_trip"),
        "safety_trip": summary.get("safety_trip"),
        "offboard_failsafes": summary.get("offboard_failsafes"),
        "rmse_true_ep_m": summary.get("rmse_true_ep_m"),
        "rmse_true_ref_m": summary.get("rmse_true_ref_m"),
        "rmse_true_follow_m": summary.get("rmse_true_follow_m"),
        "setpoints_per_s": summary.get("setpoints_per_s"),
        "state_hz": plan.get("state_hz"),
        "link_share": summary.get("link_share"),
        "uplink_mean_delay_ms": (emu.get("uplink") or {}).get("mean_delay_ms"),
        "downlink_mean_delay_ms": (emu.get("downlink") or {}).get("mean_delay_ms"),
        "uplink_max_delay_ms": (emu.get("uplink") or {}).get("max_delay_ms"),
        "dropped": (emu.get("uplink") or {}).get("dropped_total", 0)
        + (emu.get("downlink") or {}).get("dropped_total", 0),
    }


def _median(values: list[Any]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def summarise(flights: list[dict[str, Any]], rows: list[str]) -> list[dict[str, Any]]:
    """One line per row: medians over the landed flights (the link figures over all)."""
    out = []
    for row in rows:
        fl = [f for f in flights if f["row"] == row]
        landed = [f for f in fl if f["landed"]]
        rm = [f["rmse_true_ep_m"] for f in landed if f["rmse_true_ep_m"] is not None]
        out.append({
            "row": row, "what": ROW_TEXT[row], "flights": len(fl), "landed": len(landed),
            "rmse_true_ep_m": _median(rm), "rmse_min_m": min(rm) if rm else None,
            "rmse_max_m": max(rm) if rm else None,
            "rmse_true_ref_m": _median([f["rmse_true_ref_m"] for f in landed]),
            "rmse_true_follow_m": _median([f["rmse_true_follow_m"] for f in landed]),
            "setpoints_per_s": _median([f["setpoints_per_s"] for f in landed]),
            "state_hz": _median([f["state_hz"] for f in fl]),
            "link_share": _median([f["link_share"] for f in fl]),
            "uplink_mean_delay_ms": _median([f["uplink_mean_delay_ms"] for f in fl]),
            "downlink_mean_delay_ms": _median([f["downlink_mean_delay_ms"] for f in fl]),
            "trips": [f"seed {f['seed']}: {f['safety_trip'] or 'not landed'}"
                      for f in fl if not f["landed"]],
        })
    return out


def print_table(profile: str, config: str, seeds: list[int], duration_s: float,
                lines: list[dict[str, Any]], mock: str | None = None) -> None:
    mock_text = f", mock {mock}" if mock else ""
    print(f"profile {profile}, flight config {config}{mock_text}, seeds {' '.join(map(str, seeds))}, "
          f"{duration_s:g} s of tracking, virtual time; medians over the landed flights")
    print()
    print("| row | link | landed | rmse_true m [min-max] | reference m | following m "
          "| setpoints/s | state Hz | share | mean delay up / down ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for ln in lines:
        spread = (f" [{fmt(ln['rmse_min_m'], '.3f')}-{fmt(ln['rmse_max_m'], '.3f')}]"
                  if ln["rmse_min_m"] is not None else "")
        print(f"| {ln['row']} | {ln['what']} | {ln['landed']}/{ln['flights']} "
              f"| {fmt(ln['rmse_true_ep_m'], '.3f')}{spread} "
              f"| {fmt(ln['rmse_true_ref_m'], '.3f')} | {fmt(ln['rmse_true_follow_m'], '.3f')} "
              f"| {fmt(ln['setpoints_per_s'], '.1f')} | {fmt(ln['state_hz'], '.1f')} "
              f"| {fmt(ln['link_share'], '.3f')} "
              f"| {fmt(ln['uplink_mean_delay_ms'], '.0f')} / "
              f"{fmt(ln['downlink_mean_delay_ms'], '.0f')} |")
    trips = [f"{ln['row']} {t}" for ln in lines for t in ln["trips"]]
    if trips:
        print()
        print("not landed: " + "; ".join(trips))
    by = {ln["row"]: ln for ln in lines}
    steps = [(a, b) for a, b in zip(lines, lines[1:])
             if b["row"] in ("delay", "jitter", "loss", "profile") and a["row"] in ROWS[:4]]
    parts = [f"{b['row']} {b['rmse_true_ep_m'] - a['rmse_true_ep_m']:+.3f}" for a, b in steps
             if a["rmse_true_ep_m"] is not None and b["rmse_true_ep_m"] is not None]
    if parts:
        print()
        print("step from the row above, median rmse_true m: " + ", ".join(parts))
    p = by.get("profile")
    if p is not None and p["rmse_true_ref_m"] is not None and p["rmse_true_follow_m"] is not None:
        print(f"on the profile: the reference alone is {p['rmse_true_ref_m']:.3f} m off the "
              f"true target, the vehicle {p['rmse_true_follow_m']:.3f} m off its reference")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="sik57600", help="link profile (name or path)")
    ap.add_argument("--config", help="flight config (default: what companion demo --link flies)")
    ap.add_argument("--mock-config", help="the mock's vehicle (default configs/mock.toml; "
                    "configs/mock_px4sih.toml answers like PX4 SIH)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--duration", type=float, default=15.0, help="tracking time per flight, s")
    ap.add_argument("--jobs", type=int, default=2, help="flights at once (processes)")
    ap.add_argument("--rows", nargs="+", choices=ROWS, default=list(ROWS))
    ap.add_argument("--keep", type=Path, help="keep the flights' logs under this folder")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = ap.parse_args(argv)
    from companion.config_files import resolve_config
    from companion.demo_cli import link_flight_choice

    try:
        base_path = resolve_profile_path(args.profile)
        profile = load_profile(args.profile)
    except (ConfigError, ValueError) as exc:
        print(f"link_error_budget: {exc}", file=sys.stderr)
        return 2
    if profile.link.air != "queue":
        print(f"link_error_budget: {args.profile} has air = {profile.link.air!r}: only queue "
              "profiles are peeled into latency, jitter and loss", file=sys.stderr)
        return 2
    from companion.config import load_config

    config_name, target_message = link_flight_choice(args.profile)
    config = Path(args.config) if args.config else Path(resolve_config(config_name))
    try:
        load_config(config)  # a bad config: one line here, not a traceback from each worker
        if args.mock_config:
            from sitl_mock.config import load_config as load_mock_config

            load_mock_config(Path(args.mock_config))
    except (ConfigError, OSError, ValueError) as exc:
        print(f"link_error_budget: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="budget-") as tmp:
        folder = args.keep if args.keep is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        jobs = []
        for row in args.rows:
            tables = variant_tables(profile, row)
            link = str(write_variant(base_path, row, tables, folder)) if tables is not None \
                else str(base_path)
            for seed in args.seeds:
                jobs.append({"row": row, "seed": seed, "link": link, "config": str(config),
                             "duration_s": args.duration, "target_message": target_message,
                             "mock_config": args.mock_config, "wide": tables is not None,
                             "log_dir": str(folder / row / str(seed)),
                             "noise_free": row in ("no_noise", "neither"),
                             "no_disturbance": row in ("no_dist", "neither")})
        if args.jobs > 1:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                flights = list(pool.map(_fly, jobs))
        else:
            flights = [_fly(j) for j in jobs]
    lines = summarise(flights, args.rows)
    if args.json:
        print(json.dumps({"profile": profile.name, "config": str(config),
                          "mock_config": args.mock_config, "seeds": args.seeds,
                          "duration_s": args.duration, "rows": lines, "flights": flights}))
    else:
        try:
            shown = config.relative_to(ROOT)
        except ValueError:
            shown = config
        print_table(profile.name, str(shown), args.seeds, args.duration, lines, args.mock_config)
    return 0


if __name__ == "__main__":
    sys.exit(main())
