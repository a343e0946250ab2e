"""The metrics of one PX4 flight from the files it left (benchmarks/compare_px4.py): PX4's
estimate in the flight's tlog against the path (40), SIH's truth from the observer's JSON lines,
the setpoints and bytes sent, the tilts.  The rule for each figure is in compare_px4.py's
docstring; nothing here flies."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from compare import SETTLE_S  # noqa: I001 - benchmarks/ on sys.path (compare.py)
from flight_files import LINK_57600_B_S, SETPOINT_MSGIDS, uplink_on_autopilot_clock

from companion.config import Config
from companion.flightlog.tlog import scan_tlog
from companion.sim.reference import paper_reference

AT_REST_S = 2.0  # truth - estimate offset: mean over this long before arming, s (autopilot time)
LPN, ATTITUDE_QUATERNION = 32, 31  # msgids; both clients get both (the companion drops ATTITUDE)
LPN_FMT = "<I6f"  # time_boot_ms, x y z vx vy vz
ATT_Q_FMT = "<I4f3f"  # time_boot_ms, q1..q4 (w x y z), body rates
AUTOPILOT = (1, 1)


def _records(path: Path) -> list[dict[str, Any]]:
    out = []
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return out
    for line in text.splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue  # a line being written
    return out


def tlog_series(tlog: Path, msgid: int, fmt: str) -> np.ndarray:
    """The autopilot's ``msgid`` frames of ``tlog`` decoded with ``fmt`` (MAVLink 2 payloads,
    zero-truncation undone), shape (k, fields), in tlog order."""
    scan = scan_tlog(tlog)
    sel = np.flatnonzero((scan.msgid == msgid) & (scan.sysid == AUTOPILOT[0])
                         & (scan.compid == AUTOPILOT[1]) & ~scan.mavlink1)
    size = struct.calcsize(fmt)
    rows = []
    for i in sel:
        off = int(scan.frame_offset[i])
        n = scan.data[off + 1]
        payload = scan.data[off + 10: off + 10 + n]
        rows.append(struct.unpack(fmt, payload.ljust(size, b"\0")[:size]))
    return np.array(rows, dtype=np.float64).reshape(-1, len(struct.unpack(fmt, bytes(size))))


def reference(cfg: Config, t_s: np.ndarray) -> np.ndarray:
    """p_d(t) (m, NED), shape (k, 3): (40) of ``[reference]`` + flight.reference_offset_ned_m."""
    off = cfg.flight.reference_offset_ned_m
    return np.array([[paper_reference(cfg.reference, float(t))[i] + off[i] for i in range(3)]
                     for t in t_s]).reshape(-1, 3)


def observer_truth(obs: list[dict[str, Any]]) -> dict[str, Any]:
    """Truth of boot 0 about GPS_GLOBAL_ORIGIN: ``t_s`` (k,), ``p_ned_m`` (k, 3), ``tilt_deg``
    (k,); the origin; the observer's LOCAL_POSITION_NED ``lpn_t_s``, ``lpn_ned_m``; arming."""
    from sitl_mock.geo import lla_to_ned

    origin = next((r for r in obs if r["k"] == "origin" and r.get("boot") == 0), None)
    if origin is None:
        raise ValueError("no GPS_GLOBAL_ORIGIN from the observer")
    o = (origin["lat_e7"] * 1e-7, origin["lon_e7"] * 1e-7, origin["alt_mm"] * 1e-3)
    truth = [r for r in obs if r["k"] == "truth" and r.get("boot") == 0 and r["t_ms"] is not None]
    p = np.array([lla_to_ned(r["lat_e7"] * 1e-7, r["lon_e7"] * 1e-7, r["alt_mm"] * 1e-3, *o)
                  for r in truth]).reshape(-1, 3)
    q = np.array([r["q"] for r in truth]).reshape(-1, 4)
    r22 = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # body z . world z
    lpn = [r for r in obs if r["k"] == "lpn" and r.get("boot") == 0 and "x" in r]
    armed = next((r["t_ms"] * 1e-3 for r in obs if r["k"] == "hb" and r.get("armed")
                  and r.get("boot") == 0 and r["t_ms"] is not None), None)
    return {"t_s": np.array([r["t_ms"] * 1e-3 for r in truth]), "p_ned_m": p,
            "tilt_deg": np.degrees(np.arccos(np.clip(r22, -1.0, 1.0))),
            "lpn_t_s": np.array([r["t_ms"] * 1e-3 for r in lpn]),
            "lpn_ned_m": np.array([[r["x"], r["y"], r["z"]] for r in lpn]).reshape(-1, 3),
            "origin": o, "armed_s": armed}


def _rmse_max(e: np.ndarray) -> tuple[float | None, float | None]:
    return (float(np.sqrt(np.mean(e ** 2))), float(e.max())) if e.size else (None, None)


def _tilts(tlog: Path, tr: dict[str, Any], t_from: float, t_to: float) -> dict[str, float | None]:
    """Largest tilt over [t_from, t_to] of PX4's estimate (the tlog's ATTITUDE_QUATERNION) and of
    SIH's truth (the observer's quaternion), deg."""
    att = tlog_series(tlog, ATTITUDE_QUATERNION, ATT_Q_FMT)
    ta = att[:, 0] * 1e-3
    aw = (ta >= t_from) & (ta <= t_to)
    r22 = 1.0 - 2.0 * (att[aw, 2] ** 2 + att[aw, 3] ** 2)  # body z . NED down
    qw = (tr["t_s"] >= t_from) & (tr["t_s"] <= t_to)
    return {"max_tilt_deg": float(np.degrees(np.arccos(np.clip(r22, -1.0, 1.0))).max())
            if aw.any() else None,
            "max_tilt_true_deg": float(tr["tilt_deg"][qw].max()) if qw.any() else None}


def _link(tlog: Path, t0: float, t1: float) -> dict[str, Any]:
    """Setpoints and bytes we sent over [t0, t1] of autopilot time (compare.py's rule)."""
    up = uplink_on_autopilot_clock(tlog)
    t, ids, nbytes = up["t_s"], up["msgid"], up["bytes"]
    assert isinstance(t, np.ndarray) and isinstance(ids, np.ndarray) and isinstance(nbytes, np.ndarray)
    inside = (t >= t0) & (t <= t1)
    sp = inside & np.isin(ids, SETPOINT_MSGIDS)
    span = t1 - t0
    out: dict[str, Any] = {"speed_measured": up["speed"]}
    if span > 0:
        out.update(setpoints_per_s=float(sp.sum() / span), bytes_per_s=float(nbytes[sp].sum() / span),
                   uplink_bytes_per_s=float(nbytes[inside].sum() / span),
                   share_57600=float(nbytes[sp].sum() / span) / LINK_57600_B_S)
    if sp.any():
        out["setpoint_frame_bytes"] = float(nbytes[sp].mean())
    return out


def metrics_px4(f: dict[str, Any], cfg: Config) -> dict[str, Any]:
    """The row of one PX4 flight (None where the flight gave nothing to measure).  A flight that
    never tracked still gets its tilts, from arming to its last telemetry."""
    row: dict[str, Any] = {k: None for k in (
        "rmse_est_m", "max_est_m", "rmse_true_m", "max_true_m", "rmse_true_raw_m",
        "est_vs_true_rms_m", "truth_offset_ned_m", "setpoints_per_s", "bytes_per_s",
        "uplink_bytes_per_s", "share_57600", "setpoint_frame_bytes", "max_tilt_deg",
        "max_tilt_true_deg", "tracking_s", "speed_measured")}
    if not f.get("tlog") or not f.get("observer"):
        return row
    tlog = Path(f["tlog"])
    try:
        tr = observer_truth(_records(Path(f["observer"])))
    except ValueError as exc:  # no origin: the estimate's figures alone
        row["truth_error"] = str(exc)
        tr = {"t_s": np.zeros(0), "p_ned_m": np.zeros((0, 3)), "tilt_deg": np.zeros(0),
              "lpn_t_s": np.zeros(0), "lpn_ned_m": np.zeros((0, 3)), "armed_s": None}
    lpn = tlog_series(tlog, LPN, LPN_FMT)
    t_lpn = lpn[:, 0] * 1e-3
    t0, t1 = f.get("track", (None, None))
    armed = tr["armed_s"] if tr["armed_s"] is not None else t0
    if t0 is None or t1 is None:
        if armed is not None and t_lpn.size:
            row.update(_tilts(tlog, tr, armed, float(t_lpn.max())))
        return row
    row["tracking_s"] = t1 - t0
    row.update(_tilts(tlog, tr, armed, t1))
    row.update(_link(tlog, t0, t1))
    w0 = t0 + SETTLE_S
    inw = (t_lpn >= w0) & (t_lpn <= t1)
    e = np.linalg.norm(lpn[inw, 1:4] - reference(cfg, t_lpn[inw]), axis=1)
    row["rmse_est_m"], row["max_est_m"] = _rmse_max(e)
    row["est_samples"] = int(e.size)
    # the frames' offset at rest: truth - estimate over the AT_REST_S before arming
    rest = (tr["lpn_t_s"] >= armed - AT_REST_S - 0.5) & (tr["lpn_t_s"] <= armed - 0.5)
    trest = (tr["t_s"] >= armed - AT_REST_S - 0.5) & (tr["t_s"] <= armed - 0.5)
    tw = (tr["t_s"] >= w0) & (tr["t_s"] <= t1)
    p_true, t_true = tr["p_ned_m"][tw], tr["t_s"][tw]
    pd = reference(cfg, t_true)
    row["truth_samples"] = int(t_true.size)
    row["rmse_true_raw_m"] = _rmse_max(np.linalg.norm(p_true - pd, axis=1))[0]
    if not (rest.any() and trest.any()):
        return row
    offset = tr["p_ned_m"][trest].mean(axis=0) - tr["lpn_ned_m"][rest].mean(axis=0)
    row["truth_offset_ned_m"] = [round(float(x), 4) for x in offset]
    row["rmse_true_m"], row["max_true_m"] = _rmse_max(np.linalg.norm(p_true - offset - pd, axis=1))
    if inw.sum() >= 2:
        est = np.column_stack([np.interp(t_true, t_lpn[inw], lpn[inw, 1 + i]) for i in range(3)])
        row["est_vs_true_rms_m"] = _rmse_max(np.linalg.norm(p_true - offset - est, axis=1))[0]
        d = p_true - offset - est
        row["est_vs_true_rms_ned_m"] = [round(float(x), 4) for x in np.sqrt(np.mean(d ** 2, axis=0))]
    return row
