"""Issue 8: the event-triggered companion against the alternatives, on the same Case 2 flight.

    python benchmarks/compare.py [--duration S] [--speed N] [--seed N] [--json]
                                 [--methods event,position_20,...] [--out DIR] [--config F]
                                 [--autopilot mock|px4] [--link NAME]

``--autopilot px4`` flies event, periodic_20, periodic_50 and position_20 against a real PX4 SITL
instead (the paper's (40) on PX4's clock, metrics against PX4's estimate and SIH's truth):
benchmarks/compare_px4.py.  What follows is the mock (the default).  ``--link NAME``: every
method below flies through its own fresh ``companion link-emulator --profile NAME`` (same
profile, same seed), both directions counted as the emulator carried them, and the issue 13
judgement on link share: benchmarks/compare_link.py.

Every method flies the same flight against its own fresh mock PX4 (``sitl_mock``, same
``--seed``, the target's FOLLOW_TARGET reports at 20 Hz with 5 mm noise, ``--speed N``), one after
the other in one run:

* ``event``: the companion with the link profile (configs/mock_case2_lowrate.toml, ``--config``):
  rule (36) with Table II's theta and y = 0.3, our thrust term ``thrust_deviation_n = 0.5 N``,
  0.75 x Table II's K_1 and a 0.7 Hz reference smoother (the loop's bandwidth and the report
  noise, more than the threshold, set how often a held body rate must be refreshed:
  benchmarks/link_profile.py);
* ``event_flight``: what ``companion demo`` flies (configs/mock_case2.toml: Table II's gains);
* ``event_paper``: Table II's gains and the paper's rule (36) alone, ``thrust_deviation_n = 0``
  (still the 0.5 s keep-alive PX4's COM_OF_LOSS_T needs and thrust held with the rates, since
  one SET_ATTITUDE_TARGET carries both);
* ``periodic_<hz>``: ``event``'s controller and reference conditioning, SET_ATTITUDE_TARGET every
  1/hz s (``[trigger] transmit = "periodic"``).  The flight core steps once per
  LOCAL_POSITION_NED (100 Hz by default), so a period rounds up to whole steps; ``periodic_250``
  therefore also asks for LOCAL_POSITION_NED and ATTITUDE_QUATERNION at 250 Hz
  (``[flight] state_stream_hz``) and steps at 250 Hz; ``setpoints_per_s`` is what went on the
  wire.  ``periodic_20`` sends in step with the 20 Hz
  target reports (both on the mock's clock); ``periodic_25`` (40 ms against 50 ms reports) walks
  through every phase of the reports, the de-phased neighbour.  ``periodic_20_drift`` streams
  20 Hz against reports at 19.5 Hz (the only change: ``--target-rate 19.5`` of its mock), so the
  phase drifts through a full cycle every 2 s;
* ``position_20``: benchmarks/position_baseline.py, SET_POSITION_TARGET_LOCAL_NED of the
  reported target position (+ offset) at 20 Hz to the mock's own PX4-like cascade, as MAVSDK's
  offboard examples do; ``position_ff_20`` (extra) also sends the target's velocity (slope of a
  quadratic fit to the last 0.5 s of reports) as the cascade's feed-forward, the stronger client.

Metrics, the same rule for every method (autopilot time, i.e. the mock's simulated seconds):
* ``rmse_ep_m``, ``max_ep_m``: ||p - p_target - offset|| of the TRUE vehicle against the TRUE,
  noise-free target, from the mock's truth file, over [tracking start + 5 s, tracking end];
* ``setpoints_per_s``, ``bytes_per_s``: setpoint frames (SET_ATTITUDE_TARGET or
  SET_POSITION_TARGET_LOCAL_NED) sent while tracking, [tracking start, tracking end], and their
  bytes on the wire (MAVLink 2 frame: header + payload + CRC); ``uplink_bytes_per_s`` adds every
  other frame sent in that window (heartbeats, commands); ``share_57600`` = bytes_per_s / 5760 B/s
  (a 57 600 baud serial link, 8N1).
Frames are read back from each flight's .tlog (``companion.flightlog.tlog.scan_tlog``) and put on the
autopilot's clock through its time_boot_ms; tracking start/end are the companion's ``track``
steps (its sidecar) or the baseline's switch to the target / AUTO.LAND.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
BENCH = Path(__file__).resolve().parent
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))

from compare_table import add_ratios, print_table  # noqa: E402 - benchmarks/ on sys.path
from flight_files import (  # noqa: E402 - benchmarks/ on sys.path (above)
    LINK_57600_B_S,
    SETPOINT_MSGIDS,
    track_window,
    truth_errors,
    uplink_on_autopilot_clock,
)

from companion.config import Config, load_config, replace_section  # noqa: E402
from companion.demo import DEMO_CONFIG, TARGET_NOISE_M, TARGET_RATE_HZ  # noqa: E402

SETTLE_S = 5.0  # metrics window starts this long after tracking began, s
BASELINE = "position_20"
LINK_CONFIG = ROOT / "configs" / "mock_case2_lowrate.toml"  # the link profile


@dataclass(frozen=True)
class Method:
    """One row of the comparison: a companion config (or the position baseline) and its mock."""

    name: str
    what: str
    trigger: dict[str, Any] | None = None  # replace_section(cfg, "trigger", **trigger); None: as is
    flight: dict[str, Any] | None = None  # replace_section(cfg, "flight", **flight); None: as is
    config: Path | None = None  # this config file instead of the run's base (--config)
    position_hz: float | None = None  # the position baseline at this rate instead of the companion
    velocity_ff: bool = False  # the position baseline also sends a velocity feed-forward
    target_rate_hz: float = TARGET_RATE_HZ
    extra: bool = False  # not in the list (shown, and in --json, all the same)


METHODS: tuple[Method, ...] = (
    Method("event", "link profile: rule (36) y = 0.3 + thrust term, 0.75 K_1, smoother 0.7 Hz"),
    Method("event_flight", "the demo's flight config: Table II gains, rule (36) + thrust term 0.5 N",
           config=DEMO_CONFIG, extra=True),
    Method("event_paper", "Table II gains, rule (36) alone (no thrust term), keep-alive 0.5 s",
           trigger={"thrust_deviation_n": 0.0}, config=DEMO_CONFIG, extra=True),
    Method("periodic_20", "periodic 20 Hz, in step with the 20 Hz reports",
           trigger={"transmit": "periodic", "periodic_hz": 20.0}),
    Method("periodic_20_drift", "periodic 20 Hz, reports at 19.5 Hz (phase drifts)",
           trigger={"transmit": "periodic", "periodic_hz": 20.0}, target_rate_hz=19.5, extra=True),
    Method("periodic_25", "periodic 25 Hz (40 ms vs 50 ms reports: every phase)",
           trigger={"transmit": "periodic", "periodic_hz": 25.0}, extra=True),
    Method("periodic_50", "periodic 50 Hz",
           trigger={"transmit": "periodic", "periodic_hz": 50.0}),
    Method("periodic_250", "periodic 250 Hz, state streams (and so control steps) at 250 Hz",
           trigger={"transmit": "periodic", "periodic_hz": 250.0},
           flight={"state_stream_hz": 250.0}),
    Method(BASELINE, "SET_POSITION_TARGET_LOCAL_NED of the reports, 20 Hz, PX4 cascade",
           position_hz=20.0),
    Method("position_ff_20", "position_20 + velocity feed-forward (quadratic fit, 0.5 s of reports)",
           position_hz=20.0, velocity_ff=True, extra=True),
)


@dataclass
class Flight:
    """What a method's flight left behind, before the metrics."""

    ok: bool
    reason: str
    tlog: Path | None
    truth: Path
    track_start_s: float | None
    track_end_s: float | None
    mock_counters: dict[str, Any] | None = None
    notes: dict[str, Any] = field(default_factory=dict)
    link_report: dict[str, Any] | None = None  # the link emulator's report (--link)


def mock_args(speed: float, seed: int, truth: Path, target_rate_hz: float,
              target_message: str = "follow_target") -> list[str]:
    """The mock's flags for the comparison's flight (``companion demo``'s, rate aside)."""
    return ["--speed", f"{speed:g}", "--seed", str(seed), "--truth", str(truth),
            "--target-rate", f"{target_rate_hz:g}", "--target-noise", f"{TARGET_NOISE_M:g}",
            "--target-message", target_message]


def fly_companion(cfg: Config, duration_s: float, speed: float, seed: int, log_dir: Path,
                  stem: str, target_rate_hz: float = TARGET_RATE_HZ,
                  link: str | None = None, target_message: str = "follow_target") -> Flight:
    """``companion demo``'s flight (``companion.demo.run_demo``) with another config or rate;
    ``link``: through a fresh ``companion link-emulator`` of that profile (``demo --link``)."""
    from companion.demo import run_demo

    summary, ok = run_demo(duration_s, speed, log_dir, False, seed=seed, cfg=cfg,
                           target_rate_hz=target_rate_hz, stem=stem, link=link,
                           target_message=target_message)
    sidecar = summary.get("sidecar")
    t0, t1 = track_window(Path(sidecar)) if sidecar else (None, None)
    tlog = summary.get("tlog")
    return Flight(bool(ok), str(summary.get("reason", "")), Path(tlog) if tlog else None,
                  Path(summary["truth"]), t0, t1, summary.get("mock_counters"),
                  {"sent_by_cause": summary.get("sent_by_cause"),
                   "companion_rmse_ep_m": summary.get("rmse_ep_m"),
                   "offboard_failsafes": summary.get("offboard_failsafes")},
                  summary.get("link_emulator"))


def fly_position(rate_hz: float, duration_s: float, speed: float, seed: int, log_dir: Path,
                 stem: str, offset_ned_m: tuple[float, float, float],
                 takeoff_alt_m: float, velocity_ff: bool = False,
                 link: str | None = None, target_message: str = "follow_target") -> Flight:
    """The position baseline (benchmarks/position_baseline.py) against its own mock; ``link``:
    through a fresh emulator of that profile (benchmarks/compare_link.py)."""
    from position_baseline import fly

    from sitl_mock.launch import start_mock

    truth = log_dir / f"{stem}.truth.jsonl"
    kw = {"offset_ned_m": offset_ned_m, "rate_hz": rate_hz, "takeoff_alt_m": takeoff_alt_m,
          "velocity_ff": velocity_ff,  # the flight's wall time, with room for a slow start
          "wall_timeout_s": max(120.0, 60.0 + 2.0 * (duration_s + 30.0) / speed)}
    report = None
    if link is not None:
        from compare_link import fly_position_link

        res, mock, err, report = fly_position_link(
            link, seed, mock_args(speed, seed, truth, TARGET_RATE_HZ, target_message), kw,
            duration_s,
            log_dir / f"{stem}.tlog")
    else:
        mock = start_mock(*mock_args(speed, seed, truth, TARGET_RATE_HZ, target_message))
        try:
            res = fly(mock.onboard_remote, mock.onboard_port, duration_s,
                      log_dir / f"{stem}.tlog", **kw)
        finally:
            _, err = mock.stop()
    return Flight(res.ok, res.reason, Path(res.tlog), truth, res.track_start_s, res.track_end_s,
                  _counters(mock, err), {"notes": res.notes}, report)


def _counters(mock: Any, err: str) -> dict[str, Any] | None:
    try:
        return dict(mock.counters(err))
    except AssertionError:
        return None


def metrics(f: Flight, offset_ned_m: tuple[float, float, float]) -> dict[str, Any]:
    """The row of one method (None where the flight gave nothing to measure)."""
    row: dict[str, Any] = {"ok": f.ok, "reason": f.reason, "rmse_ep_m": None, "max_ep_m": None,
                           "setpoints_per_s": None, "bytes_per_s": None,
                           "uplink_bytes_per_s": None, "share_57600": None,
                           "setpoint_frame_bytes": None, "tracking_s": None,
                           "speed_measured": None, "clock_slip_s": None}
    if f.mock_counters:
        row["clock_slip_s"] = f.mock_counters.get("clock_slip_s")
    if f.track_start_s is None or f.track_end_s is None or f.tlog is None:
        return row
    t0, t1 = f.track_start_s, f.track_end_s
    row["tracking_s"] = t1 - t0
    rmse, mx, n = truth_errors(f.truth, t0 + SETTLE_S, t1, offset_ned_m)
    row.update(rmse_ep_m=rmse, max_ep_m=mx, truth_samples=n)
    up = uplink_on_autopilot_clock(f.tlog)
    row["speed_measured"] = up["speed"]
    t, ids, nbytes = up["t_s"], up["msgid"], up["bytes"]
    assert isinstance(t, np.ndarray) and isinstance(ids, np.ndarray) and isinstance(nbytes, np.ndarray)
    inside = (t >= t0) & (t <= t1)
    sp = inside & np.isin(ids, SETPOINT_MSGIDS)
    span = t1 - t0
    if span > 0:
        row["setpoints_per_s"] = float(sp.sum() / span)
        row["bytes_per_s"] = float(nbytes[sp].sum() / span)
        row["uplink_bytes_per_s"] = float(nbytes[inside].sum() / span)
        row["share_57600"] = row["bytes_per_s"] / LINK_57600_B_S
    if sp.any():
        row["setpoint_frame_bytes"] = float(nbytes[sp].mean())
    return row


def run_method(m: Method, base: Config, duration_s: float, speed: float, seed: int,
               log_dir: Path, link: str | None = None,
               target_message: str = "follow_target") -> dict[str, Any]:
    base = load_config(m.config) if m.config is not None else base
    if link is not None:  # the plan must fit the radio (as demo --link): its capacity
        from compare_link import fit_link

        base = fit_link(link, base, target_message)
    stem = f"{m.name}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    offset = tuple(float(x) for x in base.flight.reference_offset_ned_m)
    assert len(offset) == 3
    off3 = (offset[0], offset[1], offset[2])
    wall0 = time.monotonic()
    try:
        if m.position_hz is not None:
            f = fly_position(m.position_hz, duration_s, speed, seed, log_dir, stem, off3,
                             float(base.flight.takeoff_altitude_m), m.velocity_ff, link,
                             target_message)
        else:
            cfg = replace_section(base, "trigger", **m.trigger) if m.trigger else base
            cfg = replace_section(cfg, "flight", **m.flight) if m.flight else cfg
            if link is not None:
                from compare_link import same_plan_as_event

                cfg = same_plan_as_event(cfg)
            f = fly_companion(cfg, duration_s, speed, seed, log_dir, stem, m.target_rate_hz, link,
                              target_message)
        row = metrics(f, off3)
        row.update(f.notes)
        if link is not None:
            from compare_link import link_columns

            row.update(link_columns(f.link_report, f.tlog, f.track_start_s, f.track_end_s))
        row["tlog"] = str(f.tlog) if f.tlog else None
        row["truth"] = str(f.truth)
    except Exception as exc:  # noqa: BLE001 - one failed method must not hide the others
        row = {"ok": False, "reason": f"{type(exc).__name__}: {exc}", "rmse_ep_m": None,
               "max_ep_m": None, "setpoints_per_s": None, "bytes_per_s": None}
    row["what"] = m.what
    row["wall_s"] = time.monotonic() - wall0
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="tracking time per flight, s")
    ap.add_argument("--speed", type=float, default=2.0,
                    help="mock --speed (simulated s per wall s; it slows after host stalls)")
    ap.add_argument("--seed", type=int, default=1, help="mock --seed (plant noise), same for all")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--methods", default="",
                    help="comma-separated subset of: " + ", ".join(m.name for m in METHODS))
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "compare", help="logs go here")
    ap.add_argument("--config", type=Path, default=None,
                    help="the companion's config for event and periodic_* (default: the link "
                         "profile; with --link: what companion demo --link flies, e.g. "
                         "configs/mock_case2_sik.toml through a SiK radio; with --autopilot px4: "
                         "configs/px4_sitl.toml)")
    ap.add_argument("--autopilot", choices=("mock", "px4"), default="mock",
                    help="fly each method against a fresh sitl_mock (default) or PX4 SITL")
    ap.add_argument("--link", default=None, metavar="NAME",
                    help="fly every method through its own fresh `companion link-emulator "
                         "--profile NAME` (configs/links/NAME.toml or a .toml), seeded with --seed")
    args = ap.parse_args(argv)
    if args.autopilot == "px4":
        import compare_px4

        return compare_px4.main(ap, args, argv)
    target_message = "follow_target"
    if args.link is not None:  # without --config: the flight companion demo --link flies
        from companion.config import ConfigError
        from companion.config_files import resolve_config
        from companion.demo_cli import link_flight_choice

        try:
            config_name, target_message = link_flight_choice(args.link)
        except ConfigError as exc:
            ap.error(str(exc))
        args.config = args.config or resolve_config(config_name)
    args.config = args.config or LINK_CONFIG
    if not args.speed > 0 or not args.duration > SETTLE_S:
        ap.error(f"need --speed > 0 and --duration > {SETTLE_S:g} s")
    wanted = [s.strip() for s in args.methods.split(",") if s.strip()]
    known = {m.name: m for m in METHODS}
    unknown = [w for w in wanted if w not in known]
    if unknown:
        ap.error(f"unknown methods {unknown}; known: {list(known)}")
    methods = [known[w] for w in wanted] if wanted else list(METHODS)
    base = load_config(args.config)
    log_dir = args.out / time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    log_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}
    args.load_start = os.getloadavg()  # the machine is shared: say how busy it was
    for m in methods:
        if not args.json:
            print(f"flying {m.name} ...", file=sys.stderr, flush=True)
        results[m.name] = run_method(m, base, args.duration, args.speed, args.seed, log_dir,
                                     args.link, target_message)
    head = add_ratios(results, BASELINE)
    if args.link is not None:
        from compare_link import judge

        head["link_judgement"] = judge(results)
    doc = {**results, "headline": head,
           "run": {"duration_s": args.duration, "speed": args.speed, "seed": args.seed,
                   "target_rate_hz": TARGET_RATE_HZ, "target_noise_m": TARGET_NOISE_M,
                   "config": str(args.config), "settle_s": SETTLE_S,
                   "link_57600_b_s": LINK_57600_B_S, "log_dir": str(log_dir),
                   "link": args.link, "target_message": target_message,
                   "load_average_start": list(args.load_start),
                   "load_average_end": list(os.getloadavg()),
                   "command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])])}}
    (log_dir / "compare.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print_table(results, head, args, SETTLE_S)
        print(f"logs and compare.json: {log_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
