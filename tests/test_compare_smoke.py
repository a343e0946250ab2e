"""benchmarks/compare.py end to end, short: two methods against real mocks on free ports."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("rmse_ep_m", "max_ep_m", "setpoints_per_s", "bytes_per_s")


@pytest.mark.integration
def test_compare_json_has_the_keys_and_finite_numbers(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--duration", "6", "--speed", "4",
         "--methods", "event,position_20", "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    for method in ("event", "position_20"):
        row = doc[method]
        assert row["ok"], row.get("reason")
        for key in KEYS:
            assert isinstance(row[key], float) and math.isfinite(row[key]), (method, key, row[key])
        assert row["setpoints_per_s"] > 0 and row["bytes_per_s"] > 0
    head = doc["headline"]
    assert math.isfinite(head["position_20_bytes_over_event"])
    assert math.isfinite(head["event_rmse_over_position_20"])
    assert doc["run"]["speed"] == 4.0


@pytest.mark.integration
def test_periodic_250_really_streams_250_setpoints_per_autopilot_second(tmp_path: Path) -> None:
    """The flight core steps once per LOCAL_POSITION_NED: 250/s needs the 250 Hz state streams
    it asks for ([flight] state_stream_hz), counted on the autopilot's clock from the tlog."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--duration", "6", "--speed", "1",
         "--methods", "periodic_250", "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=180, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-3000:]
    row = json.loads(proc.stdout)["periodic_250"]
    assert row["ok"], row.get("reason")
    assert 240.0 <= row["setpoints_per_s"] <= 251.0


# ---------------------------------------------------------------- compare.py --autopilot px4's metrics
def _px4_flight_files(tmp: Path, err_x_m: float, rest_offset_ned_m: tuple[float, float, float],
                      tilt_deg: float, setpoints_per_s: float) -> dict[str, Any]:
    """A PX4-like flight written as its files: the client's tlog (PX4's LOCAL_POSITION_NED and
    ATTITUDE_QUATERNION at 50 Hz, our SET_ATTITUDE_TARGET at ``setpoints_per_s``) and the
    observer's JSON lines (origin, heartbeats, 10 Hz LOCAL_POSITION_NED, 50 Hz truth).  The
    estimate is p_d(t) + (err_x_m, 0, 0) while tracking [20, 30] s; the truth is the estimate +
    ``rest_offset_ned_m`` throughout (so at rest before arming at 15 s, too)."""
    import os
    import struct

    os.environ.setdefault("MAVLINK20", "1")
    import compare_px4 as cp
    from pymavlink.dialects.v20 import common as mavlink

    from companion.config import load_config
    from sitl_mock.geo import ned_to_lla

    cfg = load_config(cp.PX4_CONFIG)
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    us = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    origin = (47.397742, 8.545594, 488.0)
    t_arm, t0, t1 = 15.0, 20.0, 30.0
    half = math.radians(tilt_deg) / 2.0
    q_flying = [math.cos(half), math.sin(half), 0.0, 0.0]  # tilted about body x
    wall0 = 1.8e9
    tlog, obs = bytearray(), []
    next_sp = t0
    for k in range(0, 36 * 50):
        t = k / 50.0
        if t < t_arm:
            p, q = [0.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0]
        elif t < t0:
            p, q = [0.0, 0.0, -2.0], q_flying
        else:
            pd = cp.reference(cfg, [t])[0]
            p, q = [pd[0] + err_x_m, pd[1], pd[2]], q_flying
        ms = round(t * 1000)
        frames = [mavlink.MAVLink_local_position_ned_message(ms, *p, 0.0, 0.0, 0.0).pack(ap),
                  mavlink.MAVLink_attitude_quaternion_message(ms, *q, 0.0, 0.0, 0.0).pack(ap)]
        if t0 <= t <= t1 and t >= next_sp - 1e-9:
            next_sp += 1.0 / setpoints_per_s
            frames.append(mavlink.MAVLink_set_attitude_target_message(
                ms, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.1, 0.0, 0.0, 0.5).pack(us))
        for f in frames:
            tlog += struct.pack(">Q", int((wall0 + t) * 1e6)) + f
        truth = [p[i] + rest_offset_ned_m[i] for i in range(3)]
        lat, lon, alt = ned_to_lla(*truth, *origin)
        obs.append({"k": "truth", "t_ms": ms, "boot": 0, "lat_e7": round(lat * 1e7),
                    "lon_e7": round(lon * 1e7), "alt_mm": round(alt * 1e3), "q": q})
        if k % 5 == 0:
            obs.append({"k": "lpn", "t_ms": ms, "boot": 0, "x": p[0], "y": p[1], "z": p[2], "vz": 0.0})
        if k % 50 == 0:
            obs.append({"k": "hb", "t_ms": ms, "boot": 0, "armed": t >= t_arm, "mode": "OFFBOARD"})
    obs.insert(0, {"k": "origin", "t_ms": 0, "boot": 0, "lat_e7": round(origin[0] * 1e7),
                   "lon_e7": round(origin[1] * 1e7), "alt_mm": round(origin[2] * 1e3)})
    (tmp / "f.tlog").write_bytes(bytes(tlog))
    (tmp / "obs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in obs))
    return {"flight": {"tlog": str(tmp / "f.tlog"), "observer": str(tmp / "obs.jsonl"),
                       "track": (t0, t1)}, "cfg": cfg}


def test_px4_metrics_recover_a_known_flight(tmp_path: Path) -> None:
    """Tracking error, at-rest frame offset, setpoint rate and bytes, tilt: each known."""
    bench = str(ROOT / "benchmarks")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    import compare_px4 as cp

    offset = (0.3, -0.2, 0.5)
    made = _px4_flight_files(tmp_path, err_x_m=0.1, rest_offset_ned_m=offset, tilt_deg=12.0,
                             setpoints_per_s=8.0)
    row = cp.metrics_px4(made["flight"], made["cfg"])
    assert row["rmse_est_m"] == pytest.approx(0.1, abs=1e-4)
    assert row["max_est_m"] == pytest.approx(0.1, abs=1e-4)
    # truth is stored as 1e-7 deg / mm: about 1 cm of quantisation
    assert row["truth_offset_ned_m"] == pytest.approx(list(offset), abs=0.01)
    assert row["rmse_true_m"] == pytest.approx(0.1, abs=0.01)
    assert row["rmse_true_raw_m"] == pytest.approx(math.dist((0.1, 0, 0), (-x for x in offset)), abs=0.01)
    assert row["est_vs_true_rms_m"] < 0.01
    assert row["setpoints_per_s"] == pytest.approx(8.0, abs=0.15)
    assert row["bytes_per_s"] == pytest.approx(row["setpoints_per_s"] * row["setpoint_frame_bytes"])
    assert row["max_tilt_deg"] == pytest.approx(12.0, abs=0.01)
    assert row["max_tilt_true_deg"] == pytest.approx(12.0, abs=0.01)


def test_px4_headline_ratios_and_checks() -> None:
    bench = str(ROOT / "benchmarks")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    import compare_px4 as cp

    rows = {"event": {"ok": True, "rmse_est_m": 0.08, "rmse_true_m": 0.2, "bytes_per_s": 500.0},
            "position_20": {"ok": True, "rmse_est_m": 1.4, "rmse_true_m": 1.5, "bytes_per_s": 1300.0}}
    head = cp.headline_px4(rows)
    assert head["position_20_rmse_est_over_event"] == pytest.approx(17.5)
    assert head["event_bytes_over_position_20"] == pytest.approx(500 / 1300)
    assert head["done_when"] == {"event_15x_better_than_position_20_est": True,
                                 "event_15x_better_than_position_20_true": False,
                                 "event_at_most_half_the_bytes_of_position_20": True}
    rows["event"]["ok"] = False  # a flight that did not end well gets ratios but no verdict
    head = cp.headline_px4(rows)
    assert head["position_20_rmse_est_over_event"] == pytest.approx(17.5)
    assert head["both_flights_ok"] is False and head["done_when"] == {}
