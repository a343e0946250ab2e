"""Link budget: exact agreement with pymavlink's reader, rates, baselines, defects, CLI."""

from __future__ import annotations

import argparse
import io
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"  # before mavutil is imported: read MAVLink 2 frames
from pymavlink import mavutil
from pymavlink.dialects.v10 import common as v1

from companion.flightlog.linkbudget import analyse, report
from companion.flightlog.linkbudget_cli import add_linkbudget_parser, parse_radio, print_summary
from companion.flightlog.recorder import open_recorder
from companion.flightlog.tlog import scan_bytes, scan_tlog
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d

T0_S = 1_700_000_000.0  # UNIX s
KEY = bytes(range(32))


def _sat(i: int, rate: float = 0.1) -> object:
    return d.MAVLink_set_attitude_target_message(i, 1, 1, 128, [1, 0, 0, 0], rate, -rate, 0.0, 0.55)


def _mixed_flight(path: Path, *, signed_tail: bool = True) -> dict[str, int]:
    """A recorded flight: 100 Hz telemetry, event-triggered setpoints with causes, a GCS on v1.

    Returns the causes written, by name.
    """
    ap, me = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    gcs = v1.MAVLink(None, srcSystem=255, srcComponent=190)
    rng = np.random.default_rng(3)
    causes: Counter[str] = Counter()
    t = T0_S
    with open_recorder(path) as rec:
        for k in range(1500):  # 15 s at 100 Hz
            t += 0.01
            rec.record_frame(ap.encode(d.MAVLink_attitude_quaternion_message(
                k * 10, 1, 0, 0, 0, 0.01 * k, 0, 0)), "rx", t_unix_s=t)
            rec.record_frame(ap.encode(d.MAVLink_local_position_ned_message(
                k * 10, 0.0, 0.0, -1.0 if k % 2 else 0.0, 0, 0, 0)), "rx", t_unix_s=t + 1e-4)
            if k % 100 == 0:
                rec.record_frame(ap.encode(d.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3)),
                                 "rx", t_unix_s=t + 2e-4)
                rec.record_frame(me.encode(d.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)),
                                 "tx", cause="heartbeat", t_unix_s=t + 3e-4)
                rec.record_frame(bytes(gcs.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(gcs)), "rx",
                                 t_unix_s=t + 4e-4)
            if k == 700 and signed_tail:
                me.enable_signing(KEY, timestamp_10us=10**12)
            if k == 10 or rng.random() < 0.3:
                cause = "entry" if k == 10 else ("keepalive" if k % 7 == 0 else "trigger")
                causes[cause] += 1
                rec.record_frame(me.encode(_sat(k, 0.0 if k % 5 == 0 else 0.2)), "tx",
                                 cause=cause, t_unix_s=t + 5e-4)
    return dict(causes)


def _mavutil_count(path: Path, uplink_ids: set[tuple[int, int]]) -> tuple[dict, int]:
    mavutil.set_dialect("ardupilotmega")
    log = mavutil.mavlink_connection(str(path))
    counts: dict[tuple[str, str], list[int]] = {}
    setpoints = 0
    while (msg := log.recv_match()) is not None:
        assert msg.get_type() != "BAD_DATA"
        direction = "uplink" if (msg.get_srcSystem(), msg.get_srcComponent()) in uplink_ids else "downlink"
        row = counts.setdefault((direction, msg.get_type()), [0, 0])
        row[0] += 1
        row[1] += len(msg.get_msgbuf())
        setpoints += direction == "uplink" and msg.get_type() == "SET_ATTITUDE_TARGET"
    log.close()
    return {k: tuple(v) for k, v in counts.items()}, setpoints


def _ours(rep: dict) -> dict:
    return {(dirn, name): (v["frames"], v["bytes"])
            for dirn, table in rep["by_message"].items() for name, v in table.items()}


def test_empty_tlog_reports_nothing() -> None:
    rep = analyse(scan_bytes(b""))
    assert rep["frames"] == 0 and rep["setpoints"]["count"] == 0
    assert rep["interval_s"]["median"] is None and rep["baselines"]["20"]["frames"] == 0


@pytest.mark.parametrize("with_sidecar", [True, False])
def test_counts_agree_exactly_with_pymavlink(tmp_path: Path, with_sidecar: bool) -> None:
    tlog = tmp_path / "flight.tlog"
    causes = _mixed_flight(tlog)
    if not with_sidecar:
        tlog.with_suffix(".jsonl").unlink()
    rep = report(tlog)
    expected, n_sp = _mavutil_count(tlog, {(1, 191)})
    assert rep["direction_source"] == ("sidecar" if with_sidecar else "source_ids")
    assert _ours(rep) == expected
    assert rep["setpoints"]["count"] == n_sp == sum(causes.values())
    assert rep["frames"] == sum(v[0] for v in expected.values())
    assert rep["defects"]["count"] == 0
    assert rep["setpoints"]["by_cause"] == (causes if with_sidecar else {"unknown": n_sp})


def test_truncation_and_signature_are_counted_as_sent(tmp_path: Path) -> None:
    tlog = tmp_path / "flight.tlog"
    _mixed_flight(tlog)
    scan = scan_tlog(tlog)
    lens = Counter(zip(scan.msgid.tolist(), scan.frame_len_bytes.tolist(), scan.signed.tolist()))
    assert (82, 51, False) in lens and (82, 64, True) in lens  # unsigned / signed setpoints
    lpn = {n for (m, n, _s) in lens if m == 32}  # LOCAL_POSITION_NED: 28-byte payload untruncated
    assert 10 + 16 + 2 in lpn and max(lpn) < 10 + 28 + 2  # zeros after z (and after t) cut
    assert (0, 17, False) in lens  # MAVLink 1 heartbeat of the GCS: 6 + 9 + 2


def _mavsdk_tlog(path: Path, wall_step_us: int = 10_000) -> None:
    """MAVSDK (245/190) at 20 Hz of autopilot time, 100 Hz ATTITUDE, as pymavlink writes it."""
    ap = d.MAVLink(None, srcSystem=1, srcComponent=1)
    sdk = d.MAVLink(None, srcSystem=245, srcComponent=190)
    with path.open("wb") as fh:
        for k in range(1001):  # 10 s of autopilot time at 100 Hz telemetry
            t_us = int(T0_S * 1e6) + k * wall_step_us
            fh.write(t_us.to_bytes(8, "big") + bytes(ap.attitude_encode(k * 10, 0, 0, 0, 0, 0, 0).pack(ap)))
            if k % 5 == 0:
                fh.write((t_us + 50).to_bytes(8, "big") + bytes(_sat(k).pack(sdk)))


def test_mavsdk_style_tlog_without_sidecar_at_20_hz(tmp_path: Path) -> None:
    """Without a sidecar, direction from source ids: 20 Hz periodic costs what was sent."""
    tlog = tmp_path / "mavsdk.tlog"
    _mavsdk_tlog(tlog)
    rep = report(tlog)
    assert rep["time_base"] == "tlog" and rep["time_scale"] == 1.0
    assert rep["sidecar"] is None and rep["setpoints"]["count"] == 201
    assert rep["setpoints"]["by_cause"] == {"unknown": 201}
    assert rep["setpoint_rate_hz"]["mean"] == pytest.approx(20.0)
    assert rep["setpoint_rate_hz"]["peak_1s"] == 20
    assert rep["interval_s"]["median"] == pytest.approx(0.05)
    assert rep["baselines"]["20"]["frames"] == 201 and rep["baselines"]["20"]["saving_bytes_pct"] == 0
    assert rep["baselines"]["50"]["frames"] == 501
    assert rep["baselines"]["250"]["bytes"] == 2501 * 51
    assert rep["radios"]["px4_mav_0_rate"]["setpoint_utilisation_pct"] == pytest.approx(
        100 * 201 * 51 / 10.0 / 1200)
    for radio in rep["radios"].values():  # a half-duplex channel carries both directions
        assert radio["link_utilisation_pct"] == pytest.approx(
            radio["uplink_utilisation_pct"] + radio["downlink_utilisation_pct"])


@pytest.mark.parametrize("time_base, mean_hz", [("auto", 20.0), ("vehicle", 20.0), ("tlog", 80.0)])
def test_fast_mock_flight_is_timed_on_the_vehicle_clock(tmp_path: Path, time_base: str,
                                                        mean_hz: float) -> None:
    """A flight against the mock at --speed 4: wall stamps 4x denser than autopilot time."""
    tlog = tmp_path / "fast.tlog"
    _mavsdk_tlog(tlog, wall_step_us=2_500)
    rep = report(tlog, time_base=time_base)
    assert rep["setpoint_rate_hz"]["mean"] == pytest.approx(mean_hz, rel=1e-3)
    assert rep["duration_s"] == pytest.approx(10.0 * 20.0 / mean_hz, rel=1e-3)
    if time_base != "tlog":
        assert rep["time_base"] == "vehicle" and rep["time_scale"] == pytest.approx(4.0, rel=1e-3)
        assert rep["setpoint_rate_hz"]["peak_1s"] == 20 and rep["baselines"]["20"]["frames"] == 201
        assert rep["interval_s"]["median"] == pytest.approx(0.05, rel=1e-3)


def test_peak_rate_sees_a_burst_inside_one_second() -> None:
    sdk = d.MAVLink(None, srcSystem=1, srcComponent=191)
    rec = b""
    times_us = [0, 1_000_000, 2_000_000] + [3_000_000 + 20_000 * i for i in range(30)] + [9_000_000]
    for i, t in enumerate(times_us):
        rec += (int(T0_S * 1e6) + t).to_bytes(8, "big") + bytes(_sat(i).pack(sdk))
    rep = analyse(scan_bytes(rec))
    assert rep["setpoint_rate_hz"]["peak_1s"] == 30
    assert rep["interval_s"]["min"] == pytest.approx(0.02)
    assert rep["interval_s"]["max"] == pytest.approx(9.0 - 3.58)


@pytest.mark.parametrize("damage", ["tail", "garbage", "flip", "noise"])
def test_damaged_tlog_is_reported_not_a_crash(tmp_path: Path, damage: str) -> None:
    tlog = tmp_path / "flight.tlog"
    _mixed_flight(tlog, signed_tail=False)
    good = report(tlog)["frames"]
    data = tlog.read_bytes()
    bad = {
        "tail": data[:-5],
        "garbage": data[:5000] + b"\x00\xfd\xfe not mavlink \xfd" * 3 + data[5000:],
        "flip": data[:7001] + bytes([data[7001] ^ 0x5A]) + data[7002:],
        "noise": np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes(),
    }[damage]
    tlog.write_bytes(bad)
    if damage == "noise":  # not a single valid record: one-line error, not a report of zeros
        with pytest.raises(ValueError, match="is not a tlog"):
            report(tlog)
        return
    rep = report(tlog)
    assert rep["defects"]["count"] >= 1
    if damage == "tail":
        assert rep["defects"]["items"][-1]["kind"] == "truncated_tail"
        assert rep["frames"] == good - 1
    else:
        assert good - 2 <= rep["frames"] <= good  # the damaged record(s) only


def test_raw_mavlink_without_stamps_is_called_out() -> None:
    ap = d.MAVLink(None, srcSystem=1, srcComponent=1)
    raw = b"".join(bytes(ap.attitude_encode(k, 0.1, 0, 0, 0, 0, 0).pack(ap)) for k in range(500))
    rep = analyse(scan_bytes(raw))
    assert rep["frames"] == 0 and rep["defects"]["bad_bytes"] == len(raw)
    assert "without stamps" in rep["warnings"][0]


def test_sidecar_that_does_not_match_falls_back_to_source_ids(tmp_path: Path) -> None:
    tlog = tmp_path / "flight.tlog"
    _mixed_flight(tlog)
    side = tlog.with_suffix(".jsonl")
    side.write_text('{"k":"tx","cause":"trigger","msgid":82,"tlog_index":0}\nnot json\n')
    rep = report(tlog)
    assert rep["direction_source"] == "source_ids" and "does not match" in rep["warnings"][0]


def _run_cli(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    add_linkbudget_parser(ap.add_subparsers(dest="command"))
    args = ap.parse_args(argv)
    return int(args.func(args))


def test_cli_json_has_the_documented_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tlog = tmp_path / "flight.tlog"
    _mixed_flight(tlog)
    code = _run_cli(["link-budget", str(tlog), "--json", "--radio", "lora=300",
                     "--out", str(tmp_path / "out")])
    rep = json.loads(capsys.readouterr().out)
    assert code == 0
    assert {"count", "bytes", "by_cause"} <= rep["setpoints"].keys()
    assert {"mean", "peak_1s"} <= rep["setpoint_rate_hz"].keys()
    assert {"min", "median", "p95", "max"} <= rep["interval_s"].keys()
    assert set(rep["baselines"]) == {"20", "50", "250"}
    assert {"serial_57600", "px4_mav_0_rate", "sik_64k_air", "lora"} == set(rep["radios"])
    assert "SET_ATTITUDE_TARGET" in rep["by_message"]["uplink"]
    for name in ("fig_intervals.png", "fig_intervals_hist.png", "link_budget.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0


@pytest.mark.parametrize("argv, message", [
    (["link-budget", "missing.tlog"], "no such tlog"),
    (["link-budget", "{tlog}", "--radio", "bad"], "bad --radio"),
    (["link-budget", "{tlog}", "--radio", "x=-3"], "bad --radio"),
])
def test_cli_bad_input_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          argv: list[str], message: str) -> None:
    tlog = tmp_path / "f.tlog"
    tlog.write_bytes(b"")
    code = _run_cli([a.replace("{tlog}", str(tlog)).replace("missing", str(tmp_path / "missing"))
                     for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content, message", [
    (b"", "is empty (0 bytes)"),
    (b"hello, this is no tlog\n" * 50, "is not a tlog"),
    (b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" * 40, "is not a tlog"),
], ids=["empty", "text", "mavlink-like-bytes"])
def test_cli_empty_or_non_tlog_file_exits_non_zero_with_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, message: str) -> None:
    tlog = tmp_path / "f.tlog"
    tlog.write_bytes(content)
    assert _run_cli(["link-budget", str(tlog)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and message in captured.err
    assert len(captured.err.strip().splitlines()) == 1


def _dir_with_a_good_tlog_under_newer_bad_ones(tmp_path: Path) -> Path:
    """good.tlog (oldest), then an empty one (a failed connect) and a text file, both newer."""
    _mixed_flight(tmp_path / "good.tlog")
    (tmp_path / "failed-connect.tlog").write_bytes(b"")
    (tmp_path / "notes.tlog").write_text("not a tlog at all\n")
    for k, name in enumerate(("good.tlog", "notes.tlog", "failed-connect.tlog")):
        os.utime(tmp_path / name, (T0_S + k, T0_S + k))
    return tmp_path


def test_directory_skips_empty_and_invalid_tlogs_and_says_which_it_chose(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight_dir = _dir_with_a_good_tlog_under_newer_bad_ones(tmp_path)
    assert _run_cli(["link-budget", str(flight_dir), "--json"]) == 0
    captured = capsys.readouterr()
    rep = json.loads(captured.out)
    assert Path(rep["tlog"]).name == "good.tlog" and rep["setpoints"]["count"] > 0
    assert "using good.tlog" in captured.err
    assert "failed-connect.tlog (empty)" in captured.err and "notes.tlog (not a tlog)" in captured.err


def test_directory_without_a_usable_tlog_is_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a.tlog").write_bytes(b"")
    assert _run_cli(["link-budget", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no usable .tlog" in err and "a.tlog (empty)" in err and len(err.strip().splitlines()) == 1


def test_print_summary_prints_the_table(tmp_path: Path) -> None:
    from rich.console import Console

    tlog = tmp_path / "flight.tlog"
    _mixed_flight(tlog)
    buf = io.StringIO()
    rep = print_summary(tlog, console=Console(file=buf, width=140))
    text = buf.getvalue()
    assert "SET_ATTITUDE_TARGET" in text and "20 Hz" in text and "px4_mav_0_rate" in text
    assert rep["setpoints"]["count"] > 0


def test_parse_radio() -> None:
    assert parse_radio("lora = 300") == ("lora", 300.0)


def run_demo_or_skip(log_dir: Path) -> Path:
    """Fly ``companion demo`` (mock at 10x) into ``log_dir``; its tlog, or skip if no demo."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "companion", "demo"]
    if subprocess.run([*cmd, "--help"], capture_output=True, env=env, timeout=60, check=False).returncode != 0:
        pytest.skip("companion demo is not available")
    done = subprocess.run([*cmd, "--duration", "2", "--speed", "10", "--log", str(log_dir), "--quiet"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    tlogs = sorted(log_dir.glob("*.tlog"))
    assert tlogs, f"demo wrote no tlog (exit {done.returncode}): {done.stderr[-500:]}"
    return tlogs[-1]


@pytest.mark.integration
def test_demo_tlog_agrees_exactly_with_pymavlink(tmp_path: Path) -> None:
    tlog = run_demo_or_skip(tmp_path)
    rep = report(tlog)
    uplink = {(r["sysid"], r["compid"]) for r in rep["by_source"] if r["direction"] == "uplink"}
    expected, n_sp = _mavutil_count(tlog, uplink)
    assert rep["direction_source"] == "sidecar" and rep["defects"]["count"] == 0
    assert _ours(rep) == expected and rep["setpoints"]["count"] == n_sp > 0
    assert sum(rep["setpoints"]["by_cause"].values()) == n_sp and "unknown" not in rep["setpoints"]["by_cause"]
