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


# ---------------------------------------------------------------- compare.py --link (issue 13)
def _bench(name: str) -> Any:
    bench = str(ROOT / "benchmarks")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    import importlib

    return importlib.import_module(name)


def _report(duplex: str, capacity: float, up_b: int, down_b: int, t_s: float) -> dict[str, Any]:
    """An emulator report as companion/linkemu/edge.py writes it (the keys compare reads)."""
    def side(b: int) -> dict[str, Any]:
        return {"carried_bytes": b, "carried": b // 50, "received": b // 50 + 1,
                "dropped": {"queue": 0, "loss": 1, "burst": 0}, "mean_delay_ms": 3.0}

    return {"profile": "p", "duration_s": t_s, "capacity_bytes_s": capacity, "duplex": duplex,
            "air_share": 0.5, "uplink": side(up_b), "downlink": side(down_b)}


@pytest.mark.parametrize(("duplex", "capacity", "share", "busier"), [
    ("half", 5760.0, (576.0 + 2304.0) / 5760.0, 2304.0 / 5760.0),  # one shared air channel
    ("full", 5760.0, (576.0 + 2304.0) / (2 * 5760.0), 2304.0 / 5760.0),  # a channel each way
    ("full", 0.0, None, None),  # unlimited capacity: no share
])
def test_link_share_counts_both_directions_over_the_capacity(
        duplex: str, capacity: float, share: float | None, busier: float | None) -> None:
    cl = _bench("compare_link")
    row = cl.link_metrics(_report(duplex, capacity, 5760, 23040, 10.0))
    assert row["link_up_bytes_per_s"] == pytest.approx(576.0)
    assert row["link_down_bytes_per_s"] == pytest.approx(2304.0)
    assert row["link_share"] == (pytest.approx(share) if share is not None else None)
    assert row["link_busier_share"] == (pytest.approx(busier) if busier is not None else None)
    assert row["link_window_s"] == 10.0


def test_link_metrics_without_a_report_are_all_none() -> None:
    row = _bench("compare_link").link_metrics(None)
    assert row["link_share"] is None and row["link_up_bytes_per_s"] is None


def test_judgement_picks_the_tracking_rows_and_compares_event_with_their_least_share() -> None:
    cl = _bench("compare_link")
    rows = {"event": {"ok": True, "rmse_ep_m": 0.05, "link_share": 0.30},
            "periodic_20": {"ok": True, "rmse_ep_m": 0.04, "link_share": 0.35},
            "position_20": {"ok": True, "rmse_ep_m": 1.2, "link_share": 0.10},  # does not track
            "periodic_50": {"ok": False, "rmse_ep_m": 0.03, "link_share": 0.05,  # did not land
                            "reason": "supervisor: tilt"}}
    j = cl.judge(rows)
    assert j["tracking_rows"] == ["event", "periodic_20"]
    assert j["least_share_row"] == "event" and j["event_least_share"] is True
    rows["periodic_20"]["link_share"] = 0.2
    j = cl.judge(rows)
    assert j["least_share_row"] == "periodic_20" and j["event_least_share"] is False
    rows["event"].update(ok=False, reason="supervisor: body rates at limit")
    j = cl.judge(rows)
    assert j["event_least_share"] is False and "body rates at limit" in j["why"]
    assert j["tracking_rows"] == ["periodic_20"]


def test_share_in_the_tracking_window_counts_the_tlog_bytes_each_way(tmp_path: Path) -> None:
    """A known tlog (50 Hz telemetry down, 8 setpoints/s up during [20, 30] s, wall = autopilot
    time): bytes per second each way over the window, and their share of a half-duplex link."""
    from companion.flightlog.tlog import scan_tlog

    made = _px4_flight_files(tmp_path, err_x_m=0.0, rest_offset_ned_m=(0.0, 0.0, 0.0),
                             tilt_deg=0.0, setpoints_per_s=8.0)
    tlog = Path(made["flight"]["tlog"])
    scan = scan_tlog(tlog)
    ours = (scan.sysid == 1) & (scan.compid == 191)
    up_frame = float(scan.frame_len_bytes[ours][0])
    down_per_tick = float(scan.frame_len_bytes[~ours][:2].sum())  # LPN + AQ, 50 Hz
    got = _bench("compare_link").share_in_track_window(tlog, 21.0, 29.0, 5760.0, "half")
    assert got["link_track_wall_s"] == pytest.approx(8.0, abs=0.02)
    assert got["link_track_up_bytes_per_s"] == pytest.approx(8.0 * up_frame, rel=0.1)
    assert got["link_track_down_bytes_per_s"] == pytest.approx(50.0 * down_per_tick, rel=0.03)
    assert got["link_share_track"] == pytest.approx(
        (got["link_track_up_bytes_per_s"] + got["link_track_down_bytes_per_s"]) / 5760.0)


@pytest.mark.integration
def test_compare_over_the_wifi_emulator_counts_both_directions_of_every_row(tmp_path: Path) -> None:
    """Both methods, the position baseline too, go through their own emulator: it received
    exactly the frames each client sent and carried what each client heard; link_share is its
    carried bytes over capacity x its run; the judgement is computed."""
    from companion.flightlog.tlog import scan_tlog

    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--link", "wifi", "--duration",
         "6", "--speed", "2", "--methods", "event,position_20", "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=180, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    assert doc["run"]["link"] == "wifi"
    for method in ("event", "position_20"):
        row = doc[method]
        rep = row["link_emulator"]
        assert rep is not None and rep["profile"] == "wifi" and rep["seed"] == 1, (method, row)
        scan = scan_tlog(row["tlog"])
        ours = (scan.sysid == 1) & (scan.compid == 191)
        assert rep["uplink"]["received"] == int(ours.sum()) > 0, method
        assert rep["uplink"]["received_bytes"] == int(scan.frame_len_bytes[ours].sum())
        heard = int((~ours).sum())
        assert 0 < heard <= rep["downlink"]["carried"] <= heard * 1.02 + 5, method
        t_s = rep["duration_s"]
        assert row["link_share"] == pytest.approx(
            (rep["uplink"]["carried_bytes"] + rep["downlink"]["carried_bytes"])
            / (rep["capacity_bytes_s"] * t_s))
        assert row["link_up_bytes_per_s"] == pytest.approx(rep["uplink"]["carried_bytes"] / t_s)
    j = doc["headline"]["link_judgement"]
    assert set(j["tracking_rows"]) <= {"event", "position_20"}
    assert isinstance(j["event_least_share"], bool) and j["why"]


@pytest.mark.integration
def test_compare_over_a_sik_radio_flies_the_demo_choice(tmp_path: Path) -> None:
    """Without --config, --link sik57600 flies what companion demo --link sik57600 flies: the
    SiK config, the target in 40 B LOCAL_POSITION_NED reports, for every row's mock; the
    position baseline then needs no GPS_GLOBAL_ORIGIN, and tracks through the radio."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--link", "sik57600",
         "--duration", "6", "--speed", "1", "--methods", "position_20", "--json", "--out",
         str(tmp_path)],
        capture_output=True, text=True, timeout=180, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    assert Path(doc["run"]["config"]).name == "mock_case2_sik.toml"
    assert doc["run"]["target_message"] == "local_position_ned"
    row = doc["position_20"]
    assert row["ok"], row.get("reason")
    assert row["tracking_s"] > 5.0 and math.isfinite(row["rmse_ep_m"])
    rep = row["link_emulator"]
    assert rep["profile"] == "sik57600" and rep["capacity_bytes_s"] == 5760.0


@pytest.mark.integration
def test_position_baseline_waiting_without_an_origin_says_so(tmp_path: Path) -> None:
    """Over a saturated radio the baseline may never hear GPS_GLOBAL_ORIGIN: its wall-clock
    timeout names what it heard and what it still waited for (real UDP, real frames)."""
    import os
    import socket
    import threading
    import time

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink

    from sitl_mock.launch import free_udp_ports

    pb = _bench("position_baseline")
    listen, ap_port = free_udp_ports(2)
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.bind(("127.0.0.1", ap_port))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    stop = threading.Event()

    def autopilot() -> None:  # heartbeat + ATTITUDE, never an origin
        k = 0
        while not stop.is_set():
            msgs = [mavlink.MAVLink_attitude_message(k * 20, 0, 0, 0, 0, 0, 0)]
            if k % 50 == 0:
                msgs.append(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
            for m in msgs:
                ap.sendto(m.pack(mav), ("127.0.0.1", listen))
                mav.seq = (mav.seq + 1) % 256
            k += 1
            time.sleep(0.02)

    th = threading.Thread(target=autopilot, daemon=True)
    th.start()
    try:
        res = pb.fly(listen, ap_port, 1.0, tmp_path / "b.tlog", wall_timeout_s=2.0)
    finally:
        stop.set()
        th.join(timeout=5)
        ap.close()
    assert not res.ok
    assert res.reason.startswith("wall-clock timeout in phase wait"), res.reason
    assert "HEARTBEAT heard: yes" in res.reason and "timed telemetry: yes" in res.reason
    assert "GPS_GLOBAL_ORIGIN to place the target's reports: no" in res.reason
