"""``compare.py --autopilot px4 --link NAME``: PX4 SITL through a radio link emulator (issue 13).

Each method's fresh PX4 (benchmarks/compare_px4.py) gets a ``companion link-emulator --profile
NAME`` in the same network namespace, between PX4's onboard link and the client, as a user would
put it on loopback::

    PX4 (sends to 14540, listens on 14580)
      <-> link-emulator (--autopilot-bind 127.0.0.1:14540, --autopilot 127.0.0.1:14580,
                         --listen 127.0.0.1:14560, --companion 127.0.0.1:14541)
      <-> client (companion run --target udp:127.0.0.1:14541 / position_baseline.py --listen 14541
                  --send 14560)

PX4's GCS link (the observer's ground truth) does not go through it.  The emulator delays in wall
seconds, so PX4 must run in real time (``--speed 1``).  PX4 SITL starts its onboard link at
4 000 000 B/s (etc/init.d-posix/px4-rc.mavlink: 23 kB/s of default streams, measured); a PX4 whose
TELEM port drives a radio streams at most the profile's ``autopilot_data_rate_bytes_s``
(MAV_X_RATE 0: baud / 20 = 2880 B/s at 57 600 baud), scaling every stream down to fit.  So
before the flight the onboard instance is restarted at that rate through PX4's own shell
(:func:`limit_onboard_rate`: ``mavlink stop -u 14580`` / ``mavlink start ... -r RATE``), as the
demo starts sitl-mock with ``--data-rate``.  A config that plans its downlink
(``[link] max_share`` below 1) and names no capacity gets the profile's (as ``companion demo
--link`` does for the mock); configs/px4_sitl_sik.toml names 5760 B/s itself.

The link columns are compare_link.py's (what the emulator carried each way over its whole run,
and the tracking window's share from the client's tlog); the issue's bar for this run: the
event row flies PX4 SITL through ``sik57600`` within 0.15 m (PX4's estimate against (40)), no
failsafe (:func:`judge_px4`).
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PX4_LINK_CONFIG = ROOT / "configs" / "px4_sitl_sik.toml"  # --link without --config
EMULATED_PORTS = ("14541", "14560")  # (where the client listens, where it sends: the emulator)
PX4_ONBOARD = ("14540", "14580")  # PX4 SITL instance 0: it sends to / listens on
READY = "link-emulator ready "
READY_TIMEOUT_S = 30.0
PX4_LINK_BAR_M = 0.15  # issue 13: PX4 SITL through sik57600 within this, no failsafe, m


def link_section(link: str, config: Path) -> dict[str, Any] | None:
    """``[link]`` values the flight needs on this radio: its capacity, when ``config`` plans a
    downlink but names none (None: nothing to add)."""
    from companion.config import load_config
    from companion.linkemu.profile import load_profile

    cfg, cap = load_config(config), load_profile(link).link.capacity_bytes_s
    if cfg.link.capacity_bytes_s > 0 or cfg.link.max_share >= 1.0 or not cap > 0:
        return None
    return {"capacity_bytes_s": float(cap)}


def limit_onboard_rate(run: Any, link: str) -> float | None:
    """Restart PX4's onboard MAVLink instance (udp 14580 -> 14540, mode onboard, forwarding
    on, as px4-rc.mavlink starts it) at the profile's autopilot data rate; the rate, or None when
    the profile names none (PX4 then streams as SITL does).  RuntimeError if PX4's shell refuses."""
    from companion.linkemu.profile import load_profile

    rate = load_profile(link).link.autopilot_data_rate_bytes_s
    if not rate > 0:
        return None
    shell = str(run.px4.workdir / "bin" / "px4-mavlink")
    for args in (["stop", "-u", PX4_ONBOARD[1]],
                 ["start", "-x", "-u", PX4_ONBOARD[1], "-r", f"{rate:.0f}", "-f", "-m",
                  "onboard", "-o", PX4_ONBOARD[0]]):
        done = run.ns.run([shell, *args], timeout_s=30.0, cwd=run.px4.workdir / "rootfs")
        if done.returncode != 0:
            raise RuntimeError(f"px4 mavlink {' '.join(args)}: rc {done.returncode} "
                               f"{(done.stderr or '').strip()[-200:]}")
    return float(rate)


def start_emulator_in(ns: Any, link: str, seed: int) -> subprocess.Popen[str]:
    """``companion link-emulator`` inside ``ns`` (tests/px4/sitl.py NetNamespace) on the ports
    above; returns once it printed its ready line (RuntimeError with its stderr otherwise)."""
    argv = [sys.executable, "-m", "companion", "link-emulator", "--profile", link,
            "--autopilot", f"127.0.0.1:{PX4_ONBOARD[1]}",
            "--autopilot-bind", f"127.0.0.1:{PX4_ONBOARD[0]}",
            "--companion", f"127.0.0.1:{EMULATED_PORTS[0]}",
            "--listen", f"127.0.0.1:{EMULATED_PORTS[1]}", "--seed", str(seed), "--json"]
    proc = ns.popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            line = proc.stdout.readline()
            if line.startswith(READY):
                return proc
            if not line:
                break
        elif proc.poll() is not None:
            break
    err = ""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=10)
    raise RuntimeError("link-emulator did not start: " + ((err or "").strip()[-300:] or
                                                          f"rc {proc.returncode}"))


def stop_emulator(proc: subprocess.Popen[str]) -> dict[str, Any] | None:
    """SIGTERM the emulator; the JSON report it prints on the way out (None if none)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    from companion.linkemu.launch import report_from_output

    return report_from_output(out or "")


def judge_px4(results: dict[str, dict[str, Any]], link: str) -> dict[str, Any]:
    """The issue's bar for the event row through ``link``: ok (landed, no failsafe, tracked the
    whole --duration) and within PX4_LINK_BAR_M on PX4's estimate against the path (40)
    (``rmse_est_m``: what PX4 flights are judged on, as ``companion run``'s rmse_ep_m; SIH's
    truth drifts from EKF2's estimate by 0.3-0.6 m at --speed 1 whatever flies, the GPS's random
    walk: compare_px4.py), SIH's truth beside it."""
    ev = results.get("event", {})
    comp = ev.get("companion") or {}
    true_m, est_m = ev.get("rmse_true_m"), ev.get("rmse_est_m")
    met = bool(ev.get("ok")) and isinstance(est_m, float) and est_m <= PX4_LINK_BAR_M
    return {"link": link, "bar_m": PX4_LINK_BAR_M, "event_ok": bool(ev.get("ok")),
            "event_rmse_est_m": est_m, "event_rmse_true_m": true_m,
            "event_est_vs_true_rms_m": ev.get("est_vs_true_rms_m"),
            "event_offboard_failsafes": comp.get("offboard_failsafes"),
            "event_within_bar": met}
