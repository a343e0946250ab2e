"""Issue 12 item 5: does the mock answer like PX4?  One flight config on both, one after the other.

    python benchmarks/mock_vs_px4.py [--config configs/px4_sitl.toml]
        [--mock-config configs/mock_px4sih.toml] [--duration 10] [--speed 2] [--runs 1]
        [--only mock|px4] [--no-identify] [--out DIR] [--json]

Each run flies ``companion run --config CONFIG --reference builtin --duration D`` (the paper's
reference (40) on the autopilot's clock, so both fly the very same path) twice, each time as a
real process over real UDP:

* against ``sitl-mock --config MOCK_CONFIG --speed S`` (the PX4 SIH-like vehicle: SIH's mass,
  thrust, motor lag and drag, PX4's rate response, an EKF2-like estimate), its ground truth in the
  mock's ``--truth`` file;
* against a real PX4 SITL + SIH (``run-px4 --speed S``, in a private network namespace,
  ``tests/px4/sitl.py``; where PX4 is: ``$COMPANION_PX4_SITL``, else ``../shared/px4-sitl``), with
  a recorder on PX4's GCS link (this file, ``--record-truth``) asking for SIH's ground truth
  HIL_STATE_QUATERNION (50 Hz), ATTITUDE (100 Hz: the clock, since SIH leaves the truth's
  time_usec at 0) and GPS_GLOBAL_ORIGIN (the EKF origin: the local frame the reference is in).

Printed per autopilot (mean and median over runs) and as mock / PX4 ratios: ``rmse_ep_m`` and
``setpoints_per_s`` (the companion's own summary: estimate against reference while tracking,
after settle), ``max_tilt_deg``, ``rmse_true_ep_m`` (the TRUE position against the same
reference, same window) and, from ``companion identify FLIGHT.tlog`` on each flight, the fitted
body-rate delay and lag and the hover thrust.  The issue's criterion: RMSE and setpoints/s within
a factor 1.5 of each other.  A loop that is marginal on the vehicle has two outcomes per flight
(tracks, or falls into a saturated limit cycle of metres), on PX4 as on the mock: fly several
runs (``--runs``) and read the medians beside the means.  Exit status 0 when every flight was
flown (whatever the ratios), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DEFAULT_CONFIG = ROOT / "configs" / "px4_sitl.toml"
DEFAULT_MOCK_CONFIG = ROOT / "configs" / "mock_px4sih.toml"
AGREE_FACTOR = 1.5  # the criterion: within this factor of each other
JUDGED = ("rmse_ep_m", "setpoints_per_s")
SHOWN = ("rmse_ep_m", "setpoints_per_s", "max_tilt_deg", "rmse_true_ep_m", "rate_delay_s",
         "rate_tau_s", "hover_thrust_norm")
IDENTIFIED = ("rate_delay_s", "rate_tau_s", "hover_thrust_norm")
FLIGHT_TIMEOUT_S = 120.0  # wall seconds a flight may take beyond its simulated length at speed


# ------------------------------------------------------------------ PX4's GCS link: the truth
def record_truth(out_path: Path, px4_port: int, truth_hz: float = 50.0) -> None:
    """Run inside PX4's namespace until killed: truth, clock and EKF origin as JSON lines.

    Lines: {"k": "origin", lat_deg, lon_deg, alt_m} (GPS_GLOBAL_ORIGIN) and
    {"k": "truth", "t_s", lat_deg, lon_deg, alt_m} with ``t_s`` the newest ATTITUDE
    time_boot_ms seen before it (autopilot time)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("0.0.0.0", 14550))
    sock.settimeout(1.0)
    mav = mavlink.MAVLink(None, srcSystem=253, srcComponent=190)
    mav.robust_parsing = True
    dest = ("127.0.0.1", px4_port)

    def command(cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        msg = mavlink.MAVLink_command_long_message(sysid, 1, cmd, 0, *p)
        sock.sendto(bytes(msg.pack(mav)), dest)

    t_ms: int | None = None
    have_origin = False
    sysid = 1  # PX4 SITL instance N is system N + 1: taken from its heartbeat
    with open(out_path, "w", encoding="utf-8") as out:
        while True:
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                continue
            try:
                msgs = mav.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for m in msgs:
                kind = m.get_type()
                if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    sysid = m.get_srcSystem()
                    command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                            mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 1e6 / truth_hz)
                    command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                            1e4)
                    if not have_origin:
                        command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
                elif kind == "ATTITUDE":
                    t_ms = int(m.time_boot_ms) if t_ms is None else max(t_ms, int(m.time_boot_ms))
                elif kind == "GPS_GLOBAL_ORIGIN" and not have_origin:
                    have_origin = True
                    out.write(json.dumps({"k": "origin", "lat_deg": m.latitude * 1e-7,
                                          "lon_deg": m.longitude * 1e-7,
                                          "alt_m": m.altitude * 1e-3}) + "\n")
                elif kind == "HIL_STATE_QUATERNION" and t_ms is not None:
                    out.write(json.dumps({"k": "truth", "t_s": t_ms * 1e-3,
                                          "lat_deg": m.lat * 1e-7, "lon_deg": m.lon * 1e-7,
                                          "alt_m": m.alt * 1e-3}) + "\n")
            out.flush()


def px4_truth(path: Path) -> list[tuple[float, list[float]]]:
    """(t_s, p_ned_m) of SIH's truth, projected about the EKF origin (PX4's own projection)."""
    from sitl_mock.geo import lla_to_ned

    origin, rows = None, []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if rec["k"] == "origin":
            origin = (rec["lat_deg"], rec["lon_deg"], rec["alt_m"])
        elif rec["k"] == "truth":
            rows.append(rec)
    if origin is None:
        return []
    return [(r["t_s"], list(lla_to_ned(r["lat_deg"], r["lon_deg"], r["alt_m"], *origin)))
            for r in rows]


def mock_truth(path: Path) -> list[tuple[float, list[float]]]:
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if '"kind":"state"' not in line:
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        rows.append((rec["t_s"], rec["p_ned_m"]))
    return rows


# ------------------------------------------------------------------ metrics
def reference_track(sidecar: Path) -> tuple[list[tuple[float, list[float]]], float]:
    """The ``track`` steps' (t_s, p_d_ned_m) of a companion sidecar, and its settle_s."""
    steps, settle_s = [], 5.0
    for line in sidecar.read_text(encoding="utf-8").splitlines():
        if '"flight_start"' in line:
            try:
                settle_s = float(json.loads(line)["config"]["simulation"]["settle_s"])
            except (ValueError, KeyError, TypeError):
                pass
        if '"phase":"track"' not in line:
            continue
        try:
            sig = json.loads(line)["signals"]
            steps.append((float(sig["t_s"]), list(sig["p_d_ned_m"])))
        except (ValueError, KeyError, TypeError):
            continue
    return steps, settle_s


def true_rmse(truth: list[tuple[float, list[float]]], sidecar: Path) -> float | None:
    """RMSE of ||p_true - p_d|| over [tracking start + settle_s, tracking end] (autopilot time),
    p_d linearly interpolated between the companion's steps."""
    steps, settle_s = reference_track(sidecar)
    if len(steps) < 2 or not truth:
        return None
    t0, t1 = steps[0][0] + settle_s, steps[-1][0]
    sq, n, j = 0.0, 0, 0
    for t, p in truth:
        if not t0 <= t <= t1:
            continue
        while j + 2 < len(steps) and steps[j + 1][0] < t:
            j += 1
        (ta, pa), (tb, pb) = steps[j], steps[j + 1]
        w = 0.0 if tb <= ta else min(1.0, max(0.0, (t - ta) / (tb - ta)))
        pd = [pa[i] + w * (pb[i] - pa[i]) for i in range(3)]
        sq += math.dist(p, pd) ** 2
        n += 1
    return math.sqrt(sq / n) if n else None


def identify(tlog: str | None) -> dict[str, Any]:
    """``companion identify TLOG --json``: the fitted rate delay/lag and hover thrust (or {})."""
    if not tlog:
        return {}
    try:
        proc = subprocess.run([sys.executable, "-m", "companion", "identify", tlog, "--json",
                               "--quiet"], capture_output=True, text=True, timeout=600,
                              cwd=str(ROOT), check=False)
        rep = json.loads(proc.stdout.strip().splitlines()[-1])
    except (OSError, subprocess.TimeoutExpired, ValueError, IndexError):
        return {}
    return {k: rep.get(k) for k in IDENTIFIED}


def _last_json(text: str) -> dict[str, Any] | None:
    for line in reversed(text.strip().splitlines()):
        try:
            out = json.loads(line)
        except ValueError:
            continue
        if isinstance(out, dict):
            return out
    return None


def _companion_argv(target: str, args: argparse.Namespace, log_dir: Path) -> list[str]:
    return [sys.executable, "-m", "companion", "run", "--target", target, "--config",
            str(args.config), "--reference", "builtin", "--duration", f"{args.duration:g}",
            "--log", str(log_dir), "--json", "--quiet"]


def _result(proc: subprocess.CompletedProcess[str], truth: list[tuple[float, list[float]]],
            use_identify: bool) -> dict[str, Any]:
    summary, rc = _last_json(proc.stdout or ""), proc.returncode
    if summary is None:
        return {"flown": False, "rc": rc, "stderr": (proc.stderr or "")[-1500:]}
    sidecar = summary.get("sidecar")
    res = {k: summary.get(k) for k in ("rmse_ep_m", "setpoints_per_s", "max_tilt_deg", "landed",
                                       "offboard_failsafes", "reason", "tlog")}
    res["rc"] = rc
    res["flown"] = rc == 0 and summary.get("rmse_ep_m") is not None
    res["rmse_true_ep_m"] = true_rmse(truth, Path(sidecar)) if sidecar else None
    if use_identify:
        res.update(identify(summary.get("tlog")))
    return res


def fly_mock(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    from sitl_mock.launch import start_mock

    out.mkdir(parents=True, exist_ok=True)
    truth_path = out / "mock.truth.jsonl"
    mock = start_mock("--config", str(args.mock_config), "--speed", f"{args.speed:g}",
                      "--truth", str(truth_path), "--no-target")
    try:
        proc = subprocess.run(_companion_argv(f"udpin:127.0.0.1:{mock.onboard_remote}", args, out),
                              capture_output=True, text=True, cwd=str(ROOT), check=False,
                              timeout=FLIGHT_TIMEOUT_S + 3 * args.duration / args.speed)
    finally:
        mock.stop()
    return _result(proc, mock_truth(truth_path), not args.no_identify)


def fly_px4(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    from tests.px4.sitl import px4_sitl

    out.mkdir(parents=True, exist_ok=True)
    truth_path = out / "px4.truth.jsonl"
    # the namespace has its own /tmp (instance 0 = system 1 whatever else runs): the config's
    # folder is bound in, should it be under /tmp
    with px4_sitl(speed=args.speed, log_dir=out, keep=[args.config.resolve().parent]) as run:
        run.ns.popen([sys.executable, str(Path(__file__).resolve()), "--record-truth",
                      str(truth_path), "--px4-port", str(run.px4.gcs_local_port)],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(0.5)  # the recorder binds 14550 before the flight starts
        proc = run.ns.run(_companion_argv(run.onboard_url, args, out),
                          timeout_s=FLIGHT_TIMEOUT_S + 3 * args.duration / args.speed)
    return _result(proc, px4_truth(truth_path), not args.no_identify)


# ------------------------------------------------------------------ report
def _finite(values: list[Any]) -> list[float]:
    return [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v)]


def _mean(values: list[Any]) -> float | None:
    xs = _finite(values)
    return sum(xs) / len(xs) if xs else None


def _median(values: list[Any]) -> float | None:
    xs = sorted(_finite(values))
    if not xs:
        return None
    mid = len(xs) // 2
    return xs[mid] if len(xs) % 2 else 0.5 * (xs[mid - 1] + xs[mid])


def summarise(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Means over the runs that have the value (a flight the supervisor ended early still has its
    tilt; its RMSE only if it tracked past the settle time), the ratios, the verdict."""
    means = {who: {k: _mean([r.get(k) for r in rs]) for k in SHOWN} for who, rs in runs.items()}
    medians = {who: {k: _median([r.get(k) for r in rs]) for k in SHOWN}
               for who, rs in runs.items()}
    completed = {who: sum(1 for r in rs if r.get("flown") and r.get("landed")) for who, rs in
                 runs.items()}
    ratios = _ratios(means) if "mock" in means and "px4" in means else {}
    median_ratios = _ratios(medians) if "mock" in medians and "px4" in medians else {}
    return {"means": means, "medians": medians, "ratios": ratios, "median_ratios": median_ratios,
            "completed": completed, "agree_within_1_5x": _agree(ratios),
            "medians_agree_within_1_5x": _agree(median_ratios)}


def _ratios(table: dict[str, dict[str, float | None]]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for k in SHOWN:
        a, b = table["mock"][k], table["px4"][k]
        out[k] = a / b if a is not None and b not in (None, 0.0) else None
    return out


def _agree(ratios: dict[str, float | None]) -> bool | None:
    if not ratios:
        return None
    judged = [ratios.get(k) for k in JUDGED]
    return all(r is not None and 1 / AGREE_FACTOR <= r <= AGREE_FACTOR for r in judged)


def _fmt(x: Any, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def print_report(runs: dict[str, list[dict[str, Any]]], summ: dict[str, Any],
                 args: argparse.Namespace) -> None:
    print(f"mock vs PX4 SITL: companion run --config {args.config} --reference builtin "
          f"--duration {args.duration:g}, speed {args.speed:g}, {args.runs} run(s); "
          f"mock: {args.mock_config}")
    for who, rs in runs.items():
        for i, r in enumerate(rs):
            print(f"  {who} run {i + 1}: " + ", ".join(
                f"{k}={_fmt(r.get(k))}" for k in SHOWN) +
                f", landed={r.get('landed')}, failsafes={r.get('offboard_failsafes')}, "
                f"rc={r.get('rc')}")
    print(f"{'metric':20s} {'mock':>9s} {'px4':>9s} {'mock/px4':>9s}   medians: "
          f"{'mock':>9s} {'px4':>9s} {'mock/px4':>9s}")
    for k in SHOWN:
        row = [summ["means"].get(w, {}).get(k) for w in ("mock", "px4")]
        med = [summ["medians"].get(w, {}).get(k) for w in ("mock", "px4")]
        star = "  (judged)" if k in JUDGED else ""
        print(f"{k:20s} {_fmt(row[0]):>9s} {_fmt(row[1]):>9s} "
              f"{_fmt(summ['ratios'].get(k), '.2f'):>9s}            {_fmt(med[0]):>9s} "
              f"{_fmt(med[1]):>9s} {_fmt(summ['median_ratios'].get(k), '.2f'):>9s}{star}")
    print("flights completed (tracked, landed): " + ", ".join(
        f"{w} {summ['completed'][w]}/{len(rs)}" for w, rs in runs.items()))
    for who, rs in runs.items():
        for i, r in enumerate(rs):
            if not (r.get("flown") and r.get("landed")):
                print(f"  {who} run {i + 1} ended: {r.get('reason') or r.get('error') or ''}"
                      f"{(r.get('stderr') or '').strip()[-300:]}")
    for key, what in (("agree_within_1_5x", "means"), ("medians_agree_within_1_5x", "medians")):
        if summ[key] is not None:
            verdict = "AGREE" if summ[key] else "DO NOT AGREE"
            print(f"mock and PX4 {verdict} within {AGREE_FACTOR}x on {', '.join(JUDGED)} "
                  f"({what} over the runs)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="companion flight config")
    ap.add_argument("--mock-config", type=Path, default=DEFAULT_MOCK_CONFIG,
                    help="the mock's vehicle (sitl-mock --config)")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of tracking")
    ap.add_argument("--speed", type=float, default=2.0, help="simulation speed of both")
    ap.add_argument("--runs", type=int, default=1, help="flights on each autopilot")
    ap.add_argument("--only", choices=("mock", "px4"), help="fly one autopilot only")
    ap.add_argument("--no-identify", action="store_true", help="skip companion identify")
    ap.add_argument("--out", type=Path, default=None, help="directory of the flights' files")
    ap.add_argument("--json", action="store_true", help="print one JSON object at the end")
    ap.add_argument("--record-truth", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--px4-port", type=int, default=18570, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.record_truth is not None:
        record_truth(args.record_truth, args.px4_port)
        return 0
    if not (args.duration > 0 and args.speed > 0 and args.runs >= 1):
        ap.error("--duration and --speed must be > 0, --runs >= 1")
    out = args.out or Path("flights") / ("mock_vs_px4-" + time.strftime("%Y%m%d-%H%M%S"))
    who = [args.only] if args.only else ["mock", "px4"]
    runs: dict[str, list[dict[str, Any]]] = {w: [] for w in who}
    for i in range(args.runs):
        for w in who:
            fly = fly_mock if w == "mock" else fly_px4
            try:
                runs[w].append(fly(args, out / f"{w}-{i + 1}"))
            except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
                runs[w].append({"flown": False, "error": f"{type(exc).__name__}: {exc}"})
    summ = summarise(runs)
    report = {"config": str(args.config), "mock_config": str(args.mock_config),
              "duration_s": args.duration, "speed": args.speed, "runs": runs, **summ}
    out.mkdir(parents=True, exist_ok=True)
    (out / "mock_vs_px4.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(report))
    else:
        print_report(runs, summ, args)
    return 0 if all(r.get("flown") for rs in runs.values() for r in rs) else 1


if __name__ == "__main__":
    sys.exit(main())
