"""``compare.py --autopilot px4``: the same methods against a real PX4 SITL (SIH quadrotor).

    python benchmarks/compare.py --autopilot px4 [--duration S] [--speed N] [--config F]
                                 [--methods event,periodic_20,periodic_50,position_20] [--json]

Every method flies against its own fresh PX4 (``tests/px4/sitl.py``: ``run-px4 --speed N`` in a
private network + mount namespace, instance 0, waited to "Ready for takeoff"), one after the
other.  PX4 has no moving target, so every row flies the paper's (40) at altitude on PX4's clock:

* ``event``, ``periodic_<hz>``: ``companion run --reference builtin`` with ``--config`` (default
  configs/px4_sitl.toml, as it is; periodic rows: a config that ``extends`` it and sets
  ``[trigger] transmit = "periodic"``);
* ``position_20``: benchmarks/position_baseline.py ``--reference builtin``: (40) of the same
  config at PX4's time_boot_ms, SET_POSITION_TARGET_LOCAL_NED (position only) at 20 Hz, PX4's
  own position controller flies it; ``position_ff_20`` (extra) adds the exact velocity of (40).

Beside each flight, in the same namespace, tests/px4/observer.py on PX4's GCS link asks for SIH's
ground truth HIL_STATE_QUATERNION (50 Hz), GPS_GLOBAL_ORIGIN and HOME_POSITION, and records
LOCAL_POSITION_NED at 10 Hz; the flight client starts once it has ``AT_REST_S`` of truth.

Metrics, one rule for every row (autopilot time; p_d(t) = (40) of ``[reference]`` +
``flight.reference_offset_ned_m``, the path itself, not the companion's conditioned copy):

* ``rmse_est_m``, ``max_est_m``: ||p - p_d|| of PX4's estimate (LOCAL_POSITION_NED of the
  flight's own tlog) over [tracking start + 5 s, tracking end];
* ``rmse_true_m``, ``max_true_m``: the same of SIH's truth.  Truth (lat/lon/alt) is projected
  about GPS_GLOBAL_ORIGIN (EKF2's origin, the frame of LOCAL_POSITION_NED; PX4's azimuthal
  equidistant projection) and put on the clock of the newest GCS-link LOCAL_POSITION_NED /
  ATTITUDE time_boot_ms (SIH leaves time_usec at 0).  At rest the two frames still differ by
  tens of cm (the origin is one noisy GPS fix, height is baro-based), so the mean
  truth - estimate over the ``AT_REST_S`` before arming (``truth_offset_ned_m``) is removed:
  p_d is flown in the estimate's frame as it was at take-off, and any drift of the estimate
  after that counts as error.  ``rmse_true_raw_m`` is without that correction;
  ``est_vs_true_rms_m`` is ||estimate - corrected truth|| while tracking (per axis:
  ``est_vs_true_rms_ned_m``): the floor of any controller that flies on PX4's estimate (SIH's GPS
  has correlated, random-walk position noise, 1.5x vertically; EKF2 follows it);
* ``setpoints_per_s``, ``bytes_per_s``, ``uplink_bytes_per_s``, ``share_57600``: as on the mock
  (compare.py), from the tlog, over [tracking start, tracking end];
* ``max_tilt_deg`` (estimate: ATTITUDE_QUATERNION of the tlog) and ``max_tilt_true_deg`` (truth quaternion)
  from the first armed heartbeat to tracking end.

``ok``: the flight ended as it should (companion: exit 0, landed, no offboard failsafe; baseline:
landed and disarmed), it tracked for ``--duration`` and SIH's true tilt stayed below
``FLIPPED_DEG``.

Headline: position_20's RMSE over event's (estimate and truth) and event's setpoint bytes over
position_20's; the issue's bar: >= 15x better at <= 0.5x the bytes.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from compare import (  # noqa: I001 - benchmarks/ on sys.path (compare.py)
    BASELINE,
    LINK_57600_B_S,
    ROOT,
    SETTLE_S,
    Method,
    track_window,
)
from compare_table import fmt as _fmt
from compare_table import ratio as _ratio
from px4_metrics import AT_REST_S, _records, metrics_px4, reference  # noqa: F401 - reference: tests

from companion.config import load_config

PX4_CONFIG = ROOT / "configs" / "px4_sitl.toml"
TRUTH_HZ = 50.0  # HIL_STATE_QUATERNION asked for at this rate, Hz
CLOCK_HZ = 100.0  # observer --mode-hz: its clock (GCS-link LOCAL_POSITION_NED) at this rate, Hz
OBSERVER_WAIT_S = 60.0  # wall seconds to wait for the observer's origin and AT_REST_S of truth
FLIGHT_MARGIN_S = 120.0  # simulated s a flight may take beyond --duration (take-off, landing)
TRACK_SLACK_S = 0.1  # a row must have tracked --duration less this, s (autopilot time)
FLIPPED_DEG = 90.0  # a row whose true tilt passed this is not ok, however it ended, deg

PX4_METHODS: tuple[Method, ...] = (
    Method("event", "companion run, --config as it is (rule (36)), builtin (40)"),
    Method("periodic_20", "the same controller, SET_ATTITUDE_TARGET every 50 ms",
           trigger={"transmit": "periodic", "periodic_hz": 20.0}),
    Method("periodic_50", "the same controller, SET_ATTITUDE_TARGET every 20 ms",
           trigger={"transmit": "periodic", "periodic_hz": 50.0}),
    Method(BASELINE, "SET_POSITION_TARGET_LOCAL_NED of (40) at 20 Hz, PX4's position control",
           position_hz=20.0),
    Method("position_ff_20", "position_20 + the exact velocity of (40) as feed-forward",
           position_hz=20.0, velocity_ff=True, extra=True),
)
PX4_DEFAULT = ("event", "periodic_20", "periodic_50", BASELINE)


# ------------------------------------------------------------------ flying
def derived_config(base: Path, m: Method, folder: Path,
                   link: dict[str, Any] | None = None) -> Path:
    """``base`` itself, or a TOML in ``folder`` that extends it with ``m``'s sections (and
    ``link``: values of its ``[link]`` section, the radio's capacity)."""
    if not m.trigger and not m.flight and not link:
        return base
    lines = [f"extends = {json.dumps(str(base.resolve()))}",
             f"# compare.py --autopilot px4: {m.name}"]
    for section, values in (("trigger", m.trigger), ("flight", m.flight), ("link", link)):
        if values:
            lines.append(f"[{section}]")
            lines += [f"{k} = {json.dumps(v)}  # set by compare.py ({m.name})" for k, v in values.items()]
    path = folder / f"{m.name}.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    load_config(path)  # refused here, not inside the namespace
    return path


def _wait_observer(path: Path, proc: Any) -> str | None:
    """Wait until the observer has the origin and AT_REST_S of truth; None, or why not."""
    deadline = time.monotonic() + OBSERVER_WAIT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return f"observer exited ({proc.returncode})"
        recs = _records(path)
        truth = [r["t_ms"] for r in recs if r.get("k") == "truth" and r.get("t_ms") is not None]
        if any(r.get("k") == "origin" for r in recs) and truth and \
                truth[-1] - truth[0] >= (AT_REST_S + 0.5) * 1e3:
            return None
        time.sleep(0.2)
    return f"observer: no origin / truth within {OBSERVER_WAIT_S:g} s"


def _last_json(text: str) -> dict[str, Any] | None:
    """The companion's summary (last line) or the baseline's (the whole, indented, output)."""
    for chunk in (text, *reversed(text.strip().splitlines())):
        try:
            out = json.loads(chunk)
        except ValueError:
            continue
        if isinstance(out, dict):
            return out
    return None


def fly_px4(m: Method, config: Path, duration_s: float, speed: float, folder: Path,
            link: str | None = None, seed: int = 0) -> dict[str, Any]:
    """One method against a fresh PX4 + observer; the files it left (paths) and how it ended.
    ``link``: through a ``companion link-emulator`` of that profile in the same namespace
    (benchmarks/compare_px4_link.py), seeded with ``seed``."""
    from compare_px4_link import (
        EMULATED_PORTS,
        limit_onboard_rate,
        link_section,
        start_emulator_in,
        stop_emulator,
    )

    from tests.px4.sitl import px4_sitl

    folder.mkdir(parents=True, exist_ok=True)
    cfg_path = derived_config(config, m, folder, link_section(link, config) if link else None)
    obs_path = folder / "observer.jsonl"
    timeout_s = 60.0 + (duration_s + FLIGHT_MARGIN_S) / speed
    listen, send = ("14540", "14580") if link is None else EMULATED_PORTS
    if m.position_hz is not None:
        argv = [sys.executable, str(ROOT / "benchmarks" / "position_baseline.py"), "--listen",
                listen, "--send", send, "--reference", "builtin", "--config", str(cfg_path),
                "--rate", f"{m.position_hz:g}", "--duration", f"{duration_s:g}", "--out",
                str(folder), "--stem", m.name, "--wall-timeout", f"{timeout_s:g}"]
        argv += ["--velocity-ff"] if m.velocity_ff else []
    else:
        argv = [sys.executable, "-m", "companion", "run", "--target", f"udp:127.0.0.1:{listen}",
                "--config", str(cfg_path), "--reference", "builtin", "--duration",
                f"{duration_s:g}", "--log", str(folder), "--json", "--quiet"]
    keep = [config.resolve().parent]  # folders the namespace's processes read (its /tmp is private)
    if link and Path(link).is_file():  # a profile file of the user's (the emulator reads it)
        keep.append(Path(link).resolve().parent)
    with px4_sitl(speed=speed, log_dir=folder, keep=keep) as run:
        obs = run.observer(obs_path, "--truth-hz", f"{TRUTH_HZ:g}", "--mode-hz", f"{CLOCK_HZ:g}",
                           "--origin")
        why = _wait_observer(obs_path, obs)
        if why is not None:
            return {"ok": False, "reason": why, "observer": str(obs_path)}
        emulator = None
        if link:
            limit_onboard_rate(run, link)
            emulator = start_emulator_in(run.ns, link, seed)
        try:
            proc = run.ns.run(argv, timeout_s=timeout_s + 30.0)
        finally:
            report = stop_emulator(emulator) if emulator is not None else None
    summary = _last_json(proc.stdout or "") or {}
    out: dict[str, Any] = {"observer": str(obs_path), "config_flown": str(cfg_path),
                           "rc": proc.returncode, "summary": summary, "link_report": report}
    if not summary:
        return {**out, "ok": False, "reason": f"no JSON from the client (rc {proc.returncode}): "
                f"{(proc.stderr or '').strip()[-400:]}"}
    out["tlog"] = summary.get("tlog")
    if m.position_hz is not None:
        out.update(ok=bool(summary.get("ok")), reason=summary.get("reason"),
                   track=(summary.get("track_start_s"), summary.get("track_end_s")))
    else:
        side = summary.get("sidecar")
        landed, failsafes = summary.get("landed"), summary.get("offboard_failsafes")
        out.update(ok=proc.returncode == 0 and landed is True and not failsafes,
                   reason=summary.get("reason"),
                   track=track_window(Path(side)) if side else (None, None))
    return out


# ------------------------------------------------------------------ the run
def run_px4_method(m: Method, config: Path, duration_s: float, speed: float,
                   log_dir: Path, link: str | None = None, seed: int = 0) -> dict[str, Any]:
    wall0 = time.monotonic()
    try:
        f = fly_px4(m, config, duration_s, speed, log_dir / m.name, link, seed)
        row = metrics_px4(f, load_config(Path(f.get("config_flown", config))))
        if link is not None:
            from compare_link import link_columns

            t0, t1 = f.get("track", (None, None))
            row.update(link_columns(f.get("link_report"), Path(f["tlog"]) if f.get("tlog")
                                    else None, t0, t1))
        s = f.get("summary") or {}
        row.update(ok=f["ok"], reason=f.get("reason"), tlog=f.get("tlog"), observer=f.get("observer"),
                   track_start_s=f.get("track", (None, None))[0],
                   track_end_s=f.get("track", (None, None))[1])
        tracked = row.get("tracking_s")
        if row["ok"] and not (isinstance(tracked, float) and tracked >= duration_s - TRACK_SLACK_S):
            row.update(ok=False, reason=f"{row['reason']}; but tracked {_fmt(tracked, '.1f')} s "
                                        f"of {duration_s:g} s")
        tilt = row.get("max_tilt_true_deg")
        if isinstance(tilt, float) and tilt > FLIPPED_DEG:  # landed, but not the way it should
            row.update(ok=False, reason=f"{row['reason']}; but SIH's truth tilted {tilt:.0f} deg")
        if m.position_hz is None:  # the companion's own figures (against its conditioned p_d)
            row["companion"] = {k: s.get(k) for k in (
                "rmse_ep_m", "setpoints_per_s", "max_tilt_deg", "offboard_failsafes", "landed",
                "sent_by_cause")}
    except Exception as exc:  # noqa: BLE001 - one failed method must not hide the others
        row = {"ok": False, "reason": f"{type(exc).__name__}: {exc}"}
    row["what"] = m.what
    row["wall_s"] = time.monotonic() - wall0
    return row


def headline_px4(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """position_20 RMSE / event RMSE (estimate, truth), event bytes / position_20 bytes."""
    ev, base = results.get("event", {}), results.get(BASELINE, {})
    for row in results.values():
        row["bytes_per_s_ratio_vs_position_20"] = _ratio(row.get("bytes_per_s"), base.get("bytes_per_s"))
        row["rmse_true_ratio_vs_position_20"] = _ratio(row.get("rmse_true_m"), base.get("rmse_true_m"))
    head: dict[str, Any] = {
        "position_20_rmse_est_over_event": _ratio(base.get("rmse_est_m"), ev.get("rmse_est_m")),
        "position_20_rmse_true_over_event": _ratio(base.get("rmse_true_m"), ev.get("rmse_true_m")),
        "event_bytes_over_position_20": _ratio(ev.get("bytes_per_s"), base.get("bytes_per_s")),
    }
    checks: dict[str, bool] = {}
    head["both_flights_ok"] = bool(ev.get("ok") and base.get("ok"))
    if not head["both_flights_ok"]:  # ratios shown, but no verdict on a failed flight
        head["done_when"] = checks
        return head
    for k in ("est", "true"):
        r = head[f"position_20_rmse_{k}_over_event"]
        if r is not None:
            checks[f"event_15x_better_than_position_20_{k}"] = r >= 15.0
    if head["event_bytes_over_position_20"] is not None:
        checks["event_at_most_half_the_bytes_of_position_20"] = head["event_bytes_over_position_20"] <= 0.5
    head["done_when"] = checks
    return head


def run_px4(methods: list[Method], config: Path, duration_s: float, speed: float,
            log_dir: Path, quiet: bool, link: str | None = None,
            seed: int = 0) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    results: dict[str, dict[str, Any]] = {}
    for m in methods:
        if not quiet:
            print(f"flying {m.name} against PX4 SITL ...", file=sys.stderr, flush=True)
        results[m.name] = run_px4_method(m, config, duration_s, speed, log_dir, link, seed)
    head = headline_px4(results)
    if link is not None:
        from compare_link import judge
        from compare_px4_link import judge_px4

        head["px4_link_bar"] = judge_px4(results, link)
        # the share judgement of compare.py --link, on PX4's estimate (rmse_est_m)
        head["link_judgement"] = judge({n: {**r, "rmse_ep_m": r.get("rmse_est_m")}
                                        for n, r in results.items()})
    return results, head


def print_table_px4(results: dict[str, dict[str, Any]], head: dict[str, Any], args: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"(40) at altitude against PX4 SITL (SIH): --duration {args.duration:g} "
                    f"--speed {args.speed:g}, config {args.config}; metrics over tracking start "
                    f"+ {SETTLE_S:g} s .. end, vs the path (40)")
    cols = ("method", "ok", "rmse est", "max est", "rmse true", "max true", "est-true",
            "setpoints/s", "setpoint B/s", "uplink B/s", "share 57600", "tilt max",
            "tilt true", "speed")
    link = getattr(args, "link", None)
    if link:
        import compare_link

        cols += compare_link.table_columns()
        t.title += f"; through link-emulator --profile {link} --seed {args.seed}"
    for col in cols:
        t.add_column(col, justify="left" if col == "method" else "right")
    for name, r in results.items():
        share = r.get("share_57600")
        extra = compare_link.table_cells(r) if link else []
        t.add_row(name, "yes" if r.get("ok") else "NO", _fmt(r.get("rmse_est_m"), ".3f"),
                  _fmt(r.get("max_est_m"), ".3f"), _fmt(r.get("rmse_true_m"), ".3f"),
                  _fmt(r.get("max_true_m"), ".3f"), _fmt(r.get("est_vs_true_rms_m"), ".3f"),
                  _fmt(r.get("setpoints_per_s"), ".1f"), _fmt(r.get("bytes_per_s"), ".0f"),
                  _fmt(r.get("uplink_bytes_per_s"), ".0f"),
                  _fmt(share * 100 if isinstance(share, float) else None, ".1f") + " %",
                  _fmt(r.get("max_tilt_deg"), ".1f"), _fmt(r.get("max_tilt_true_deg"), ".1f"),
                  _fmt(r.get("speed_measured"), ".2f"), *extra)
    con = Console(width=260 if link else 220)
    con.print(t)
    for name, r in results.items():
        off = r.get("truth_offset_ned_m")
        rest = f"truth - estimate at rest {off} m (removed; truth RMSE without that " \
               f"{_fmt(r.get('rmse_true_raw_m'), '.3f')} m)" if off else "no truth while tracking"
        con.print(f"{name}: {r.get('reason')}; {rest}"
                  + (f"; companion's own rmse_ep_m {_fmt(r['companion'].get('rmse_ep_m'), '.3f')}"
                     if r.get("companion") else ""))
    con.print("headline: position_20 RMSE / event RMSE = "
              f"{_fmt(head['position_20_rmse_est_over_event'], '.1f')} (estimate), "
              f"{_fmt(head['position_20_rmse_true_over_event'], '.1f')} (truth); event B/s / "
              f"position_20 B/s = {_fmt(head['event_bytes_over_position_20'], '.3f')}; "
              f"done-when checks: {head['done_when']}")
    if link:
        bar = head["px4_link_bar"]
        con.print(f"issue 13's bar through {link}: the event row ok (landed, no failsafe) and "
                  f"rmse est <= {bar['bar_m']:g} m: "
                  f"{'yes' if bar['event_within_bar'] else 'NO'} (ok {bar['event_ok']}, estimate "
                  f"{_fmt(bar['event_rmse_est_m'], '.3f')} m, truth "
                  f"{_fmt(bar['event_rmse_true_m'], '.3f')} m of which estimate - truth "
                  f"{_fmt(bar['event_est_vs_true_rms_m'], '.3f')} m, offboard failsafes "
                  f"{bar['event_offboard_failsafes']})")
        for line in compare_link.summary_lines(results, head["link_judgement"]):
            con.print(line)


def main(ap: Any, args: Any, argv: list[str] | None) -> int:
    """compare.py's ``main`` with ``--autopilot px4`` (its parser and parsed arguments)."""
    if not args.speed > 0 or not args.duration > SETTLE_S:
        ap.error(f"need --speed > 0 and --duration > {SETTLE_S:g} s")
    if args.link is not None:
        from compare_px4_link import PX4_LINK_CONFIG

        from companion.config import ConfigError
        from companion.linkemu.profile import load_profile

        try:
            load_profile(args.link)
        except ConfigError as exc:
            ap.error(str(exc))
        if args.speed != 1.0:
            ap.error("--autopilot px4 --link needs --speed 1: the emulator delays in wall seconds")
        args.config = args.config or PX4_LINK_CONFIG
    args.config = args.config or PX4_CONFIG
    known = {m.name: m for m in PX4_METHODS}
    wanted = [s.strip() for s in args.methods.split(",") if s.strip()] or list(PX4_DEFAULT)
    unknown = [w for w in wanted if w not in known]
    if unknown:
        ap.error(f"unknown methods on PX4 {unknown}; known: {list(known)}")
    from tests.px4.sitl import unavailable_reason

    reason = unavailable_reason()
    if reason is not None:
        print(f"compare.py --autopilot px4: {reason}", file=sys.stderr)
        return 2
    load_config(args.config)
    log_dir = (args.out / "px4" / time.strftime("%Y%m%d-%H%M%S", time.gmtime())).resolve()
    log_dir.mkdir(parents=True, exist_ok=True)
    results, head = run_px4([known[w] for w in wanted], args.config, args.duration,
                           args.speed, log_dir, args.json, args.link, args.seed)
    doc = {**results, "headline": head,
           "run": {"autopilot": "px4", "duration_s": args.duration, "speed": args.speed,
                   "config": str(args.config), "settle_s": SETTLE_S, "at_rest_s": AT_REST_S,
                   "truth_hz": TRUTH_HZ, "link_57600_b_s": LINK_57600_B_S,
                   "link": args.link, "seed": args.seed,
                   "log_dir": str(log_dir),
                   "command": " ".join([Path(sys.argv[0]).name,
                                        *(argv if argv is not None else sys.argv[1:])])}}
    (log_dir / "compare.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print_table_px4(results, head, args)
        print(f"logs and compare.json: {log_dir}")
    return 0 if all(r.get("ok") for r in results.values()) else 1
