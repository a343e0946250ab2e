"""Link-budget scan vs pymavlink's full parse of the same synthetic tlog, frames per second.

Why: the issue wants a one-hour flight reported in seconds and the scan at least 10x faster
than ``mavutil.mavlink_connection(path)`` + ``recv_match``. The tlog is built from real
pymavlink-encoded frames: autopilot telemetry at ``--telemetry-hz`` (ATTITUDE_QUATERNION and
LOCAL_POSITION_NED), HEARTBEAT and SYS_STATUS at 1 Hz, and event-triggered
SET_ATTITUDE_TARGET from the companion (random intervals, about ``--setpoint-hz``).

    python benchmarks/bench_linkbudget.py                 # 10 min flight
    python benchmarks/bench_linkbudget.py --seconds 3600  # one hour (the full parse is slow)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"  # before mavutil is imported

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as d

from companion.flightlog.linkbudget import analyse
from companion.flightlog.tlog import scan_tlog

T0_US = 1_700_000_000 * 1_000_000  # UNIX us


def write_synthetic_tlog(path: Path, seconds: float, telemetry_hz: float, setpoint_hz: float,
                         seed: int = 0) -> int:
    """Write the tlog; returns the number of frames."""
    rng = np.random.default_rng(seed)
    ap = d.MAVLink(None, srcSystem=1, srcComponent=1)
    me = d.MAVLink(None, srcSystem=1, srcComponent=191)
    records: list[tuple[int, bytes]] = []
    dt_us = int(1e6 / telemetry_hz)
    n_tel = int(seconds * telemetry_hz)
    for k in range(n_tel):
        t = T0_US + k * dt_us
        ms = k * dt_us // 1000
        x = float(np.sin(k * 1e-3))
        records.append((t, bytes(ap.attitude_quaternion_encode(ms, 1.0, 0.01 * x, 0.0, 0.0, x, -x, 0.1).pack(ap))))
        records.append((t + 100, bytes(ap.local_position_ned_encode(ms, x, 2 * x, -5.0, 0.1, 0.0, x).pack(ap))))
        if k % int(telemetry_hz) == 0:
            records.append((t + 200, bytes(ap.heartbeat_encode(2, 12, 129, 6 << 16, 4, 3).pack(ap))))
            records.append((t + 300, bytes(ap.sys_status_encode(1, 1, 1, 500, 12000, -1, 80, 0, 0, 0, 0, 0, 0).pack(ap))))
    t = 0.0
    while t < seconds:
        t += float(rng.exponential(1.0 / setpoint_hz))
        w = float(rng.normal(0, 0.3))
        records.append((T0_US + int(t * 1e6), bytes(d.MAVLink_set_attitude_target_message(
            int(t * 1e3), 1, 1, 128, [1, 0, 0, 0], w, -w, 0.0, 0.55).pack(me))))
    records.sort(key=lambda r: r[0])
    with path.open("wb") as fh:
        fh.write(b"".join(t_us.to_bytes(8, "big") + frame for t_us, frame in records))
    return len(records)


def full_parse(path: Path) -> int:
    """pymavlink's full decode of every frame (what a naive report would do)."""
    log = mavutil.mavlink_connection(str(path))
    n = 0
    while log.recv_match() is not None:
        n += 1
    log.close()
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0, help="flight duration, s")
    ap.add_argument("--telemetry-hz", type=float, default=100.0, help="telemetry rate, Hz")
    ap.add_argument("--setpoint-hz", type=float, default=40.0, help="mean setpoint rate, Hz")
    ap.add_argument("--keep", type=Path, help="write the tlog here instead of a temp dir")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep or Path(tmp) / "bench.tlog"
        t0 = time.perf_counter()
        n = write_synthetic_tlog(path, args.seconds, args.telemetry_hz, args.setpoint_hz)
        print(f"tlog: {n} frames, {path.stat().st_size / 1e6:.1f} MB, {args.seconds:.0f} s flight "
              f"(written in {time.perf_counter() - t0:.1f} s)")

        t0 = time.perf_counter()
        scan = scan_tlog(path)
        t_scan = time.perf_counter() - t0
        rep = analyse(scan)
        t_report = time.perf_counter() - t0
        assert scan.n_frames == n and not scan.defects

        t0 = time.perf_counter()
        n_full = full_parse(path)
        t_full = time.perf_counter() - t0
        assert n_full == n, (n_full, n)

    print(f"{'':28s}{'seconds':>10s}{'frames/s':>14s}")
    print(f"{'link-budget scan (+CRC)':28s}{t_scan:10.2f}{n / t_scan:14,.0f}")
    print(f"{'link-budget scan + report':28s}{t_report:10.2f}{n / t_report:14,.0f}")
    print(f"{'pymavlink full parse':28s}{t_full:10.2f}{n / t_full:14,.0f}")
    print(f"speed-up: scan {t_full / t_scan:.1f}x, whole report {t_full / t_report:.1f}x "
          f"({rep['setpoints']['count']} setpoints, {rep['setpoint_rate_hz']['mean']:.1f} Hz mean)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
