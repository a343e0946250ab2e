"""What a comparison flight left on disk, read back: its sidecar's tracking window, the mock's
truth file, and the frames of its tlog on the autopilot's clock (benchmarks/compare.py and the
modules beside it; no flying here)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.flightlog.tlog import scan_tlog

LINK_57600_B_S = 5760.0  # 57 600 baud, 10 bits per byte (8N1), B/s
SETPOINT_MSGIDS = (82, 84)  # SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED
AUTOPILOT_IDS = (1, 1)
CLIENT_IDS = (1, 191)  # the companion and the baseline both send as system 1, component 191
CLOCK_MSGIDS = (30, 31, 32)  # ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED: time_boot_ms first


def track_window(sidecar: Path) -> tuple[float | None, float | None]:
    """Autopilot time (s) of the first and last ``track`` step in a companion sidecar."""
    t0 = t1 = None
    try:
        with open(sidecar, encoding="utf-8") as fh:
            for line in fh:
                if '"phase":"track"' not in line:
                    continue
                try:
                    t = float(json.loads(line)["signals"]["t_s"])
                except (ValueError, KeyError, TypeError):
                    continue
                t0 = t if t0 is None else t0
                t1 = t
    except OSError:
        return None, None
    return t0, t1


def truth_errors(truth: Path, t0_s: float, t1_s: float,
                 offset_ned_m: tuple[float, float, float]) -> tuple[float | None, float | None, int]:
    """RMSE and max of ||p - p_target - offset|| (m) over truth states with t0 <= t_s <= t1."""
    sq, mx, n = 0.0, 0.0, 0
    with open(truth, encoding="utf-8") as fh:
        for line in fh:
            if '"kind":"state"' not in line:
                continue
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a cut last line
            tp = rec.get("target_p_ned_m")
            if tp is None or not t0_s <= rec["t_s"] <= t1_s:
                continue
            en = math.dist(rec["p_ned_m"], [tp[i] + offset_ned_m[i] for i in range(3)])
            sq += en * en
            mx = max(mx, en)
            n += 1
    return (math.sqrt(sq / n), mx, n) if n else (None, None, 0)


def autopilot_clock(tlog: Path) -> tuple[Any, np.ndarray, np.ndarray]:
    """(scan, wall_us, veh_s): the autopilot's timed telemetry in a tlog, its receive stamps
    (us) and its time_boot_ms (s, made monotonic: UDP may reorder by a frame), shapes (k,)."""
    scan = scan_tlog(tlog)
    ap = (scan.sysid == AUTOPILOT_IDS[0]) & (scan.compid == AUTOPILOT_IDS[1])
    sel = np.flatnonzero(ap & np.isin(scan.msgid, CLOCK_MSGIDS) & ~scan.mavlink1)
    if sel.size < 2:
        raise ValueError(f"{tlog}: no timed autopilot telemetry")
    arr = np.frombuffer(scan.data, dtype=np.uint8)
    start = scan.frame_offset[sel] + 10
    plen = arr[scan.frame_offset[sel] + 1].astype(np.int64)
    ms = np.zeros(sel.size, dtype=np.int64)
    for k in range(4):  # little-endian uint32; MAVLink 2 zero-truncation reads as zeros
        ms |= np.where(plen > k, arr[np.minimum(start + k, arr.size - 1)], 0).astype(np.int64) << (8 * k)
    return scan, scan.t_us[sel].astype(np.float64), np.maximum.accumulate(ms / 1e3)


def uplink_on_autopilot_clock(tlog: Path) -> dict[str, np.ndarray | float]:
    """Frames we sent, each on the autopilot's clock: ``t_s``, ``msgid``, ``bytes`` (arrays of
    shape (k,)), and the autopilot seconds per wall second of the flight (``speed``)."""
    scan, wall_us, veh_s = autopilot_clock(tlog)
    up = np.flatnonzero((scan.sysid == CLIENT_IDS[0]) & (scan.compid == CLIENT_IDS[1]))
    speed = float((veh_s[-1] - veh_s[0]) / ((wall_us[-1] - wall_us[0]) / 1e6))
    return {"t_s": np.interp(scan.t_us[up].astype(np.float64), wall_us, veh_s),
            "msgid": scan.msgid[up], "bytes": scan.frame_len_bytes[up], "speed": speed}
