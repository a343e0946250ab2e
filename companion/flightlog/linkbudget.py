"""Link budget of a recorded flight: what the link carried and what that means for a radio.

``companion link-budget FLIGHT.tlog`` answers: how many frames and bytes per direction and
message type (as framed on the wire, MAVLink 2 zero-truncation as sent), how many setpoints
(SET_ATTITUDE_TARGET from the companion), why they were sent (the recorder's sidecar), how
often (mean, peak over any 1 s, inter-event intervals), what periodic streaming at 20 / 50 /
250 Hz would have cost on the same flight, and how much of a radio's capacity that is.

Direction: with the sidecar, ``uplink`` is what the recorder tagged ``tx``; without it (a
MAVProxy / pymavlink tlog of a MAVSDK flight) ``uplink`` is every frame from a source that
sends SET_ATTITUDE_TARGET and is not the autopilot (system 1, component 1).

The report is a plain dict (:func:`analyse`, :func:`report`) so the JSON output, the table
and the demo's summary share one computation. No sockets here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.flightlog.sidecar import Sidecar, read_sidecar, sidecar_path_for
from companion.flightlog.tlog import (
    MSGID_SET_ATTITUDE_TARGET,
    TlogScan,
    message_name,
    require_frames,
    resolve_tlog,
    scan_tlog,
)

SCHEMA = "companion.linkbudget/1"
AUTOPILOT_IDS = (1, 1)  # (sysid, compid) of PX4's autopilot component
BASELINE_RATES_HZ = (20, 50, 250)  # MAVSDK offboard default, and two faster streams
SETPOINT_FRAME_BYTES = 51  # unsigned SET_ATTITUDE_TARGET: 10 header + 39 payload + 2 CRC
SETPOINT_FRAME_BYTES_SIGNED = 64  # + 13-byte signature
DEFAULT_RADIOS_B_S: dict[str, float] = {
    "serial_57600": 5760.0,  # 57 600 baud, 8N1: 10 bits per byte
    "px4_mav_0_rate": 1200.0,  # PX4's default MAV_0_RATE telemetry budget on a serial link
    "sik_64k_air": 8000.0,  # SiK radio at 64 kbit/s air rate
}


def _f(x: float) -> float | None:
    """JSON-safe float: non-finite -> None."""
    return float(x) if math.isfinite(x) else None


def directions(scan: TlogScan, side: Sidecar | None) -> tuple[np.ndarray, str, list[str]]:
    """Boolean uplink mask of shape (n,), how it was decided (``sidecar`` / ``source_ids``),
    and warnings (e.g. a sidecar shorter than its tlog)."""
    warnings: list[str] = []
    n = scan.n_frames
    if side is not None and side.tx:
        idx = np.array(sorted(side.tx), dtype=np.int64)
        ids = np.array([side.tx[int(i)][1] for i in idx], dtype=np.int64)
        inside = idx < n
        agree = scan.msgid[idx[inside]] == ids[inside]
        if inside.all() and agree.all():
            up = np.zeros(n, dtype=bool)
            up[idx] = True
            # frames from the companion's own ids that the sidecar does not tag: the sidecar
            # was cut short (or lost records), so they are uplink all the same, and said so
            src = scan.sysid * 256 + scan.compid
            ours = np.unique(src[idx])
            untagged = np.isin(src, ours) & ~up
            if untagged.any():
                after = int((np.flatnonzero(untagged) > idx.max()).sum()) if idx.size else 0
                ids = ", ".join(f"{int(s) // 256}/{int(s) % 256}" for s in ours)
                warnings.append(
                    f"sidecar {side.path.name} ends before the tlog: {int(untagged.sum())} frames "
                    f"from the companion ({ids}) are not in it, {after} of them after its last "
                    "tx record")
                up |= untagged
            return up, "sidecar", warnings
        warnings.append(
            f"sidecar {side.path.name} does not match the tlog "
            f"({int((~inside).sum())} tx records past its end, {int((~agree).sum())} with another "
            "message id): direction taken from source ids"
        )
    src = scan.sysid * 256 + scan.compid
    ap = AUTOPILOT_IDS[0] * 256 + AUTOPILOT_IDS[1]
    senders = np.unique(src[(scan.msgid == MSGID_SET_ATTITUDE_TARGET) & (src != ap)])
    if senders.size:
        return np.isin(src, senders), "source_ids", warnings
    return src != ap, "source_ids", warnings


def _by_message(scan: TlogScan, mask: np.ndarray) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    ids = scan.msgid[mask]
    lens = scan.frame_len_bytes[mask]
    uniq, inv = np.unique(ids, return_inverse=True)
    frames = np.bincount(inv, minlength=uniq.size)
    nbytes = np.bincount(inv, weights=lens, minlength=uniq.size)
    for k in np.argsort(-nbytes, kind="stable"):
        out[message_name(int(uniq[k]))] = {
            "msgid": int(uniq[k]), "frames": int(frames[k]), "bytes": int(nbytes[k])}
    return out


def _by_source(scan: TlogScan, up: np.ndarray) -> list[dict[str, Any]]:
    src = scan.sysid * 256 + scan.compid
    rows = []
    for s in np.unique(src):
        m = src == s
        rows.append({"sysid": int(s // 256), "compid": int(s % 256),
                     "direction": "uplink" if up[m].any() else "downlink",
                     "frames": int(m.sum()), "bytes": int(scan.frame_len_bytes[m].sum())})
    return rows


TIME_BOOT_MS_FIRST_MSGIDS = (30, 31, 32, 33)  # ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
# GLOBAL_POSITION_INT: time_boot_ms (uint32) is the first payload field on the wire.  Not
# ATTITUDE_TARGET (83): in body-rate OFFBOARD PX4 stamps it from a stale attitude setpoint (its
# time_boot_ms stood still for seconds, measured on PX4 SITL), which spoilt the fit
TIME_SCALE_TOLERANCE = 0.05  # |scale - 1| below this: the tlog clock is taken as the vehicle's


def autopilot_time_scale(scan: TlogScan) -> float | None:
    """Autopilot seconds per tlog second, from the autopilot's time_boot_ms; None if unknown.

    Why: a flight against the mock at ``--speed N`` is stamped on the wall clock, N times
    faster than the vehicle lived it; rates and bytes per second must be on the vehicle's
    time to mean anything for a radio. Fitted by least squares; None when the fit is poor
    (e.g. an autopilot reboot) or the autopilot sent no timed telemetry.
    """
    sel = np.flatnonzero((scan.sysid == AUTOPILOT_IDS[0]) & (scan.compid == AUTOPILOT_IDS[1])
                         & np.isin(scan.msgid, TIME_BOOT_MS_FIRST_MSGIDS) & ~scan.mavlink1)
    if sel.size < 10:
        return None
    sel = sel[:: max(1, sel.size // 20_000)]  # plenty for a straight line
    arr = np.frombuffer(scan.data, dtype=np.uint8)
    start = scan.frame_offset[sel] + 10
    plen = arr[scan.frame_offset[sel] + 1].astype(np.int64)
    ms = np.zeros(sel.size, dtype=np.int64)
    for k in range(4):  # little-endian uint32, zero-truncated payloads read as zeros
        ms |= np.where(plen > k, arr[np.minimum(start + k, arr.size - 1)], 0).astype(np.int64) << (8 * k)
    t_v = ms / 1e3
    t_w = (scan.t_us[sel] - scan.t_us[sel][0]) / 1e6
    if t_w[-1] - t_w[0] < 1.0 or t_v.max() - t_v.min() < 1.0:
        return None
    slope, icept = np.polyfit(t_w, t_v, 1)
    resid = t_v - (slope * t_w + icept)
    if not slope > 0 or np.sqrt(np.mean(resid**2)) > 0.05 * (t_v.max() - t_v.min()):
        return None
    return float(slope)


def decided_times_s(side: Sidecar | None) -> np.ndarray | None:
    """Autopilot instants (s, sorted) of the flight core's ``flight_setpoint`` records, if any."""
    if side is None:
        return None
    t = [r.get("t_s") for r in side.others if r.get("k") == "event" and r.get("kind") == "flight_setpoint"]
    if not t or not all(isinstance(x, (int, float)) for x in t):
        return None
    return np.sort(np.asarray(t, dtype=float))


def analyse(scan: TlogScan, side: Sidecar | None = None,
            radios_b_s: dict[str, float] | None = None, time_base: str = "auto") -> dict[str, Any]:
    """The link-budget report of a scanned tlog (schema ``companion.linkbudget/1``).

    ``time_base``: ``tlog`` (the recorder's stamps), ``vehicle`` (stamps rescaled to the
    autopilot's time_boot_ms) or ``auto`` (vehicle when the two clocks differ by over 5 %).
    Unless ``tlog``, setpoint instants are the flight core's own (sidecar ``flight_setpoint``
    ``t_s``, autopilot time) when the sidecar has one per SET_ATTITUDE_TARGET sent.
    """
    if time_base not in ("auto", "tlog", "vehicle"):
        raise ValueError(f"bad time base {time_base!r}: expected auto, tlog or vehicle")
    radios = dict(DEFAULT_RADIOS_B_S if radios_b_s is None else radios_b_s)
    up, direction_source, warnings = directions(scan, side)
    n = scan.n_frames
    t_us = scan.t_us
    scale = autopilot_time_scale(scan) if time_base != "tlog" else None
    if time_base == "vehicle" and scale is None:
        warnings.append("no usable autopilot time_boot_ms: times are the tlog's")
    if scale is None or (time_base == "auto" and abs(scale - 1.0) < TIME_SCALE_TOLERANCE):
        scale = 1.0
    else:
        warnings.append(f"the autopilot's clock ran {scale:.3g}x the tlog's (mock --speed?): "
                        "rates and bytes per second are on the autopilot's time")
    used_base = "vehicle" if scale != 1.0 else "tlog"
    if n == 0 and scan.defects:
        warnings.append("no valid tlog record (8-byte UNIX us stamp + MAVLink frame): "
                        "a raw MAVLink log without stamps, or not a tlog at all")
    duration_s = float(t_us.max() - t_us.min()) / 1e6 * scale if n else 0.0

    sp = up & (scan.msgid == MSGID_SET_ATTITUDE_TARGET)
    sp_idx = np.flatnonzero(sp)
    sp_t_us = np.sort(t_us[sp_idx])
    count = int(sp_idx.size)
    sp_bytes = int(scan.frame_len_bytes[sp_idx].sum())
    signed = bool(count and scan.signed[sp_idx].mean() > 0.5)
    by_cause: dict[str, int] = {}
    by_cause_bytes: dict[str, int] = {}
    if direction_source == "sidecar" and side is not None:
        for i in sp_idx:
            cause = side.tx.get(int(i), ("unknown", -1))[0]
            by_cause[cause] = by_cause.get(cause, 0) + 1
            by_cause_bytes[cause] = by_cause_bytes.get(cause, 0) + int(scan.frame_len_bytes[i])
    elif count:
        by_cause, by_cause_bytes = {"unknown": count}, {"unknown": sp_bytes}
    sp_t_s, setpoint_clock = (sp_t_us - (sp_t_us[0] if count else 0)) / 1e6 * scale, used_base
    decided = decided_times_s(side) if direction_source == "sidecar" and time_base != "tlog" else None
    if decided is not None and decided.size == count and count:
        sp_t_s, setpoint_clock = decided - decided[0], "sidecar"  # exact autopilot instants
    span_s = float(sp_t_s[-1]) if count else 0.0

    intervals_s = np.diff(sp_t_s)
    interval: dict[str, Any]
    if intervals_s.size:
        interval = {"count": int(intervals_s.size), "min": float(intervals_s.min()),
                    "median": float(np.median(intervals_s)),
                    "p95": float(np.percentile(intervals_s, 95)), "max": float(intervals_s.max())}
    else:
        interval = {"count": 0, "min": None, "median": None, "p95": None, "max": None}
    if count:  # setpoints in any window [t_k, t_k + 1 s), 1 ns of slack for float rounding
        in_window = np.searchsorted(sp_t_s, sp_t_s + (1.0 - 1e-9), side="left") - np.arange(count)
        peak_1s = float(in_window.max())
    else:
        peak_1s = 0.0
    mean_hz = (count - 1) / span_s if count > 1 and span_s > 0 else None

    frame_b = SETPOINT_FRAME_BYTES_SIGNED if signed else SETPOINT_FRAME_BYTES
    baselines: dict[str, dict[str, Any]] = {}
    for rate in BASELINE_RATES_HZ:
        frames = math.floor(span_s * rate + 1e-9) + 1 if count else 0
        b = frames * frame_b
        baselines[str(rate)] = {
            "rate_hz": rate, "frames": frames, "frame_bytes": frame_b, "bytes": b,
            "bytes_per_s": _f(b / span_s) if span_s > 0 else None,
            "saving_frames_pct": _f(100.0 * (1 - count / frames)) if frames else None,
            "saving_bytes_pct": _f(100.0 * (1 - sp_bytes / b)) if b else None,
        }

    up_bytes = int(scan.frame_len_bytes[up].sum())
    down_bytes = int(scan.frame_len_bytes[~up].sum())
    sp_b_s = sp_bytes / span_s if span_s > 0 else None
    up_b_s = up_bytes / duration_s if duration_s > 0 else None
    down_b_s = down_bytes / duration_s if duration_s > 0 else None
    radio_out: dict[str, dict[str, Any]] = {}
    def pct(b_s: float | None, cap_b_s: float) -> float | None:
        return _f(100.0 * b_s / cap_b_s) if b_s is not None else None

    for name, cap in radios.items():
        radio_out[name] = {
            "capacity_bytes_per_s": cap,
            "setpoint_utilisation_pct": pct(sp_b_s, cap),
            "uplink_utilisation_pct": pct(up_b_s, cap),
            "downlink_utilisation_pct": pct(down_b_s, cap),
            # both directions on one channel (a SiK radio is half-duplex), same time base
            "link_utilisation_pct": pct(up_b_s + down_b_s, cap)
            if up_b_s is not None and down_b_s is not None else None,
            "baseline_utilisation_pct": {k: pct(v["bytes_per_s"], cap) for k, v in baselines.items()},
        }

    defects = [{"offset": d.offset, "length_bytes": d.length_bytes, "kind": d.kind}
               for d in scan.defects]
    return {
        "schema": SCHEMA,
        "direction_source": direction_source,
        "time_base": used_base,
        "time_scale": scale,  # vehicle seconds per tlog second
        "setpoint_clock": setpoint_clock,  # tlog | vehicle (rescaled tlog) | sidecar (t_s decided)
        "warnings": warnings,
        "duration_s": duration_s,
        "frames": n,
        "bytes": int(scan.frame_len_bytes.sum()),
        "defects": {
            "count": len(defects),
            "bad_bytes": int(sum(d.length_bytes for d in scan.defects)),
            "truncated_tail_bytes": int(sum(d.length_bytes for d in scan.defects
                                            if d.kind == "truncated_tail")),
            "items": defects[:100],
        },
        "by_direction": {
            "uplink": {"frames": int(up.sum()), "bytes": up_bytes, "bytes_per_s": _f(up_b_s or math.nan)},
            "downlink": {"frames": int((~up).sum()), "bytes": down_bytes,
                         "bytes_per_s": _f(down_b_s or math.nan)},
        },
        "by_message": {"uplink": _by_message(scan, up), "downlink": _by_message(scan, ~up)},
        "by_source": _by_source(scan, up),
        "setpoints": {"count": count, "bytes": sp_bytes, "signed": signed, "span_s": span_s,
                      "bytes_per_s": _f(sp_b_s) if sp_b_s is not None else None,
                      "by_cause": by_cause, "by_cause_bytes": by_cause_bytes},
        "setpoint_rate_hz": {"mean": _f(mean_hz) if mean_hz is not None else None, "peak_1s": peak_1s},
        "interval_s": interval,
        "baselines": baselines,
        "radios": radio_out,
    }


def setpoint_indices(scan: TlogScan, side: Sidecar | None = None) -> np.ndarray:
    """Frame indices (shape (k,), in tlog order) of the companion's SET_ATTITUDE_TARGET."""
    up, _, _ = directions(scan, side)
    return np.flatnonzero(up & (scan.msgid == MSGID_SET_ATTITUDE_TARGET))


def setpoint_times_s(scan: TlogScan, side: Sidecar | None = None) -> np.ndarray:
    """UNIX times (s) of the companion's SET_ATTITUDE_TARGET frames, sorted, shape (k,)."""
    return np.sort(scan.t_us[setpoint_indices(scan, side)]) / 1e6


def report(tlog_path: str | Path, *, sidecar: str | Path | None = None,
           radios_b_s: dict[str, float] | None = None, out_dir: str | Path | None = None,
           time_base: str = "auto") -> dict[str, Any]:
    """Scan ``tlog_path`` (sidecar found beside it unless given) and return the report dict.

    With ``out_dir`` the interval figures (Figs 8/15 style) and ``link_budget.json`` are
    written there and listed under ``files``. Raises ValueError on unreadable input, and on
    a file with no valid record (empty, or not a tlog): a report of zeros would say nothing.
    """
    tlog = resolve_tlog(tlog_path)
    scan = scan_tlog(tlog)
    require_frames(scan, tlog)
    side_p = Path(sidecar) if sidecar is not None else sidecar_path_for(tlog)
    side = (read_sidecar(side_p, frozenset({"tx", "event"}), frozenset({"flight_setpoint"}))
            if side_p is not None else None)
    rep = analyse(scan, side, radios_b_s, time_base)
    rep["tlog"] = str(tlog)
    rep["sidecar"] = str(side_p) if side_p is not None else None
    if out_dir is not None:
        out = Path(out_dir)
        t_s = setpoint_times_s(scan, side)
        t_s = (t_s - (t_s[0] if t_s.size else 0.0)) * rep["time_scale"]
        decided = decided_times_s(side)
        if rep["setpoint_clock"] == "sidecar" and decided is not None:
            t_s = decided
        files = write_interval_figures(t_s, out, tlog.stem)
        (out / "link_budget.json").write_text(json.dumps(rep, indent=1), encoding="utf-8")
        rep["files"] = [str(p) for p in files] + [str(out / "link_budget.json")]
    return rep


def write_interval_figures(tx_t_s: np.ndarray, out: Path, label: str) -> list[Path]:
    """Inter-event intervals over time (Figs 8/15 style) and their histogram, as PNG.

    ``tx_t_s`` has shape (k,): the setpoint instants in seconds (any origin).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    iv = np.diff(tx_t_s)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    if iv.size:
        ax.stem(tx_t_s[1:], iv, markerfmt=".", basefmt=" ")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$t_{k+1} - t_k$ (s)")
    ax.set_title(f"{label}: consecutive inter-event intervals (Figs 8/15)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p_time = out / "fig_intervals.png"
    fig.savefig(p_time, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.6))
    if iv.size:
        ax.hist(iv * 1e3, bins=min(60, max(5, iv.size // 5)))
    ax.set_xlabel("interval (ms)")
    ax.set_ylabel("count")
    ax.set_title(f"{label}: histogram of inter-event intervals ({iv.size})")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p_hist = out / "fig_intervals_hist.png"
    fig.savefig(p_hist, dpi=110)
    plt.close(fig)
    return [p_time, p_hist]


# ---------------------------------------------------------------- presentation
