"""Replay: figures from a synthetic sidecar, UDP re-stream received in full, verify machinery."""

from __future__ import annotations

import argparse
import json
import math
import os
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"  # before mavutil is imported
from pymavlink import mavutil

from companion.flightlog.recorder import open_recorder
from companion.flightlog.replay import (
    FlightInputs,
    Setpoint,
    add_replay_parser,
    command_mask,
    compare_setpoints,
    is_command_message,
    replay_target,
    restream,
    verify,
    write_replay,
)
from companion.flightlog.tlog import scan_tlog
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d

T0_S = 1_700_000_000.0  # UNIX s at boot of the fake vehicle
ALL_FIGURES = {"fig_path_3d.png", "fig_ep.png", "fig_thrust.png", "fig_omega.png",
               "fig_theta_norm.png", "fig_disturbance.png", "fig_intervals.png"}


def _input_to_setpoint(data: dict[str, Any]) -> Setpoint:
    """The fake 'flight core': the setpoint a logged input makes it decide."""
    u = float(data["u"])
    return Setpoint(data["time_boot_ms"] / 1e3, (0.1 * u, -0.2 * u, 0.05), 0.5 + 0.01 * u, data["cause"])


def fake_rerun(inputs: FlightInputs) -> list[Setpoint]:
    return [_input_to_setpoint(r["data"]) for r in inputs.inputs if r["data"]["send"]]


def _flight(tmp: Path, *, signals: str = "all", truth: bool = True, alter: int | None = None,
            alter_sidecar: int | None = None, seconds: float = 4.0) -> Path:
    """A recorded flight at 50 Hz control steps; returns the tlog path."""
    tlog = tmp / "flight.tlog"
    ap, me = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    clock_s = [T0_S]
    n_sent = 0
    with open_recorder(tlog, clock=lambda: clock_s[0]) as rec:
        for k in range(int(seconds * 50)):
            t_s = k * 0.02
            clock_s[0] = T0_S + t_s
            ms = round(t_s * 1000)
            rec.record_frame(ap.encode(d.MAVLink_local_position_ned_message(ms, t_s, 0, -2, 1, 0, 0)), "rx")
            p = [math.sin(t_s), math.cos(t_s), -2.0]
            p_d = [math.sin(t_s) + 0.1, math.cos(t_s), -2.0]
            sig: dict[str, Any] = {
                "p_ned_m": p, "p_d_ned_m": p_d, "e_p_m": list(np.subtract(p, p_d)),
                "thrust_n": 14.7 + 0.1 * math.sin(3 * t_s), "omega_frd_rad_s": [0.1, 0.0, -0.1],
                "theta_norm": 0.01 * k, "d_hat_n": [0.5, 0.0, 0.2 * math.sin(t_s)]}
            if signals == "some":
                sig = {"e_p_m": sig["e_p_m"], "thrust_n": sig["thrust_n"]}
            send = k % 3 == 0 or k % 7 == 0
            data = {"time_boot_ms": ms, "u": math.sin(0.3 * k), "send": send,
                    "cause": "entry" if k == 0 else "trigger"}
            rec.record_event("flight_input", seq=k, type="Fake", data=data)  # as companion/app.py
            if send:
                sp = _input_to_setpoint(data)
                thrust = sp.thrust_norm + (1e-3 if alter == n_sent else 0.0)
                rec.record_frame(me.encode(d.MAVLink_set_attitude_target_message(
                    ms + 7, 1, 1, 128, [1, 0, 0, 0], *sp.omega_frd_rad_s, thrust)),
                    "tx", cause=sp.cause)
                rec.record_event("flight_setpoint", seq=k, omega_frd_rad_s=sp.omega_frd_rad_s,
                                 thrust_norm=sp.thrust_norm, cause=sp.cause,
                                 t_s=sp.t_s + (1e-6 if alter_sidecar == n_sent else 0.0))
                n_sent += 1
            rec.record_step(sig, t_s)
    if truth:
        with (tmp / "mock-truth.jsonl").open("w") as fh:
            fh.write(json.dumps({"kind": "header", "schema": "sitl_mock.truth/1", "mass_kg": 1.5}) + "\n")
            for k in range(int(seconds * 100) + 1):
                fh.write(json.dumps({"kind": "state", "t_s": k / 100, "time_boot_ms": k * 10,
                                     "p_ned_m": [0, 0, -2], "d_ned_m_s2": [0.3, 0.0, 0.1],
                                     "mass_kg": 1.5}) + "\n")
    return tlog


def _cli(argv: list[str], **kw: Any) -> int:
    ap = argparse.ArgumentParser()
    add_replay_parser(ap.add_subparsers(dest="command"))
    args = ap.parse_args(argv)
    return int(args.func(args, **kw))


# ------------------------------------------------------------------ figures
def test_figures_from_a_full_sidecar_and_truth(tmp_path: Path) -> None:
    tlog = _flight(tmp_path)
    out = tmp_path / "out"
    assert _cli(["replay", str(tlog), "--out", str(out)]) == 0
    assert {p.name for p in out.glob("*.png")} == ALL_FIGURES
    md = (out / "summary.md").read_text()
    for name in ALL_FIGURES:
        assert f"]({name})" in md
    # this synthetic flight has no flight_start record (m_o) nor attitude in its truth
    assert "true D = m d only (no m_o in the sidecar), from mock-truth.jsonl" in md
    assert "Skipped" not in md


def test_missing_signals_skip_their_figures_and_say_so(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, signals="some", truth=False)
    res = write_replay(tlog, tmp_path / "out")
    assert {p.name for p in res.figures} == {"fig_ep.png", "fig_thrust.png", "fig_intervals.png"}
    assert {p.name for p in (tmp_path / "out").glob("*.png")} == {p.name for p in res.figures}
    md = res.summary.read_text()
    assert "fig_omega.png: no omega" in md and "no truth file" in md


def test_tlog_without_sidecar_gives_the_interval_figure(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, truth=False)
    tlog.with_suffix(".jsonl").unlink()
    res = write_replay(tlog, tmp_path / "out")
    assert [p.name for p in res.figures] == ["fig_intervals.png"]
    assert any("no sidecar" in s for s in res.skipped)


def test_link_budget_times_setpoints_by_the_flight_cores_instants(tmp_path: Path) -> None:
    from companion.flightlog.linkbudget import report

    rep = report(_flight(tmp_path, truth=False))
    assert rep["setpoint_clock"] == "sidecar" and rep["setpoints"]["by_cause"]["entry"] == 1
    assert rep["interval_s"]["min"] == pytest.approx(0.02) and rep["interval_s"]["max"] == pytest.approx(0.06)


# ------------------------------------------------------------------ re-stream
def test_restream_keeps_order_and_scaled_timing() -> None:
    now = [0.0]
    sent: list[tuple[float, bytes]] = []
    frames = [(1_000_000, b"a"), (1_500_000, b"b"), (1_400_000, b"c"), (3_000_000, b"d")]
    n = restream(frames, lambda b: sent.append((now[0], b)), speed=2.0,
                 clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    assert n == 4 and [b for _, b in sent] == [b"a", b"b", b"c", b"d"]
    assert [t for t, _ in sent] == pytest.approx([0.0, 0.25, 0.25, 1.0])


@pytest.mark.parametrize("url, kind", [
    ("udp:127.0.0.1:14550", "udpout"),  # the old form keeps its meaning here: send
    ("udpout:localhost:9", "udpout"), ("udpout://127.0.0.1:9", "udpout"),
    ("tcp://1.2.3.4:5", "tcp"), ("serial:///dev/ttyUSB0:57600", "serial"),
    ("udpin:0.0.0.0:14550", None), ("udp://:14550", None),  # listening forms: refused
    ("udp:127.0.0.1:0", None)])
def test_replay_target(url: str, kind: str | None) -> None:
    if kind is not None:
        assert replay_target(url).kind == kind
    else:
        with pytest.raises(ValueError):
            replay_target(url)


@pytest.mark.parametrize("name, command", [
    ("COMMAND_LONG", True), ("COMMAND_INT", True), ("SET_MODE", True), ("SET_ATTITUDE_TARGET", True),
    ("SET_POSITION_TARGET_LOCAL_NED", True), ("PARAM_SET", True), ("MISSION_ITEM_INT", True),
    ("RC_CHANNELS_OVERRIDE", True), ("COMMAND_ACK", False), ("HEARTBEAT", False),
    ("LOCAL_POSITION_NED", False), ("FOLLOW_TARGET", False), ("PARAM_VALUE", False)])
def test_which_messages_replay_holds_back(name: str, command: bool) -> None:
    assert is_command_message(name) is command


@pytest.mark.parametrize("allow", [True, False], ids=["allow-commands", "default"])
def test_restream_is_received_in_full_by_pymavlink(tmp_path: Path, allow: bool) -> None:
    """Every frame with --allow-commands; without it all but the setpoints (held back)."""
    tlog = _flight(tmp_path, seconds=2.0)
    scan = scan_tlog(tlog)
    keep = np.ones(scan.n_frames, dtype=bool) if allow else ~command_mask(scan)
    expected = [bytes(scan.frame(i)) for i in np.flatnonzero(keep)]
    assert allow or 0 < len(expected) < scan.n_frames
    mavutil.set_dialect("ardupilotmega")
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    port = listener.port.getsockname()[1]
    got: list[bytes] = []
    try:
        sender = threading.Thread(target=_cli, args=(["replay", str(tlog), "--to",
                                                      f"udpout:127.0.0.1:{port}", "--speed", "8",
                                                      *(["--allow-commands"] if allow else [])],))
        sender.start()
        while len(got) < len(expected):
            msg = listener.recv_match(blocking=True, timeout=5)
            if msg is None:
                break
            got.append(bytes(msg.get_msgbuf()))
        sender.join(timeout=10)
    finally:
        listener.close()
    assert got == expected


# ------------------------------------------------------------------ verify
def test_compare_identical_is_ok() -> None:
    sp = [Setpoint(0.01, (0.1, 0.2, 0.3), 0.5, "trigger")]
    assert compare_setpoints(sp, sp).ok and compare_setpoints([], []).ok


def test_compare_reports_where_and_by_how_much() -> None:
    rec = [Setpoint(0.01, (0.1, 0.2, 0.3), 0.5), Setpoint(0.02, (0.1, 0.2, 0.3), 0.5)]
    new = [Setpoint(0.01, (0.1, 0.2, 0.3), 0.5), Setpoint(0.021, (0.1, 0.25, 0.3), 0.5),
           Setpoint(0.03, (0.0, 0.0, 0.0), 0.5)]
    res = compare_setpoints(rec, new)
    assert not res.ok and res.n_mismatches == 3
    fields = [(m.index, m.field) for m in res.mismatches]
    assert fields == [(1, "t_s"), (1, "omega_y"), (2, "extra")]
    assert res.mismatches[1].delta == pytest.approx(0.05)
    assert "setpoint 1 at t=0.020 s: omega_y" in res.describe()


def test_compare_within_tolerance_and_float32() -> None:
    a = [Setpoint(1.0, (0.1, 0.2, 0.3), 0.5)]
    b = [Setpoint(1.0 + 1e-12, (0.1, 0.2, 0.3 + 1e-10), 0.5)]
    assert compare_setpoints(a, b).ok
    c = [Setpoint(5.0, (0.1 + 1e-9, 0.2, 0.3), 0.5)]  # same float32, different double
    assert compare_setpoints(a, c, compare_time=False, as_float32=True).ok


def test_verify_passes_on_an_untouched_recording(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, truth=False)
    res = verify(tmp_path, fake_rerun)  # a directory works as FLIGHT
    assert res.ok and res.n_recorded == res.n_recomputed > 50 and res.max_abs_delta == 0.0
    assert _cli(["replay", str(tlog), "--verify"], rerun=fake_rerun) == 0


@pytest.mark.parametrize("where, stage, field", [("tlog", "wire", "thrust_norm"),
                                                 ("sidecar", "rerun", "t_s")])
def test_verify_fails_on_an_altered_setpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                             where: str, stage: str, field: str) -> None:
    kw = {"alter": 17} if where == "tlog" else {"alter_sidecar": 17}
    tlog = _flight(tmp_path, truth=False, **kw)
    assert _cli(["replay", str(tlog), "--verify"], rerun=fake_rerun) == 1
    out = capsys.readouterr().out
    assert "MISMATCH, 1 difference" in out and f"[{stage}] setpoint 17 at t=" in out
    assert f"s: {field} recorded" in out


def test_verify_without_decisions_compares_the_wire(tmp_path: Path) -> None:
    tlog = _flight(tmp_path, truth=False, alter=3)
    side = tlog.with_suffix(".jsonl")
    side.write_text("".join(line + "\n" for line in side.read_text().splitlines()
                            if "flight_setpoint" not in line))
    res = verify(tlog, fake_rerun)
    assert not res.ok and [(m.stage, m.index, m.field) for m in res.mismatches] == [
        ("rerun", 3, "thrust_norm")]


def test_verify_of_a_recording_without_its_flight_config_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tlog = _flight(tmp_path, truth=False, seconds=0.5)  # synthetic: no flight_start record
    assert _cli(["replay", str(tlog), "--verify"]) == 2
    err = capsys.readouterr().err
    assert "no flight_start record" in err and len(err.strip().splitlines()) == 1


def test_verify_of_a_directory_skips_an_empty_newer_tlog(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A failed connect used to leave an empty tlog; the newest file then verified 'OK, 0'."""
    tlog = _flight(tmp_path, truth=False)
    empty = tmp_path / "later.tlog"
    empty.write_bytes(b"")
    os.utime(tlog, (T0_S, T0_S))
    os.utime(empty, (T0_S + 60, T0_S + 60))
    assert _cli(["replay", str(tmp_path), "--verify"], rerun=fake_rerun) == 0
    captured = capsys.readouterr()
    assert "using flight.tlog" in captured.err and "later.tlog (empty)" in captured.err
    assert "verify: OK" in captured.out and "OK, 0 setpoints" not in captured.out


def test_replay_of_an_empty_tlog_is_one_line_error(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "f.tlog"
    empty.write_bytes(b"")
    assert _cli(["replay", str(empty), "--verify"], rerun=fake_rerun) == 2
    err = capsys.readouterr().err
    assert "is empty" in err and len(err.strip().splitlines()) == 1


def _cut_after_a_step(sidecar: Path, fraction: float) -> None:
    """Keep the sidecar's lines up to the step record nearest ``fraction`` of the file."""
    lines = sidecar.read_text().splitlines(keepends=True)
    steps = [i for i, line in enumerate(lines) if line.startswith('{"k":"step"')]
    cut = steps[int(fraction * len(steps))] + 1
    sidecar.write_text("".join(lines[:cut]))


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_verify_fails_when_the_sidecar_is_shorter_than_the_tlog(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fraction: float) -> None:
    tlog = _flight(tmp_path, truth=False)
    _cut_after_a_step(tlog.with_suffix(".jsonl"), fraction)
    res = verify(tlog, fake_rerun)
    assert not res.ok and "flight.jsonl ends before the tlog" in res.describe()
    assert _cli(["replay", str(tlog), "--verify"], rerun=fake_rerun) == 1
    assert "MISMATCH" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["replay", "{dir}/none.tlog", "--out", "{dir}/o"], "no such tlog"),
    (["replay", "{tlog}"], "nothing to do"),
    (["replay", "{tlog}", "--to", "udpin:127.0.0.1:5"], "replay sends"),
    (["replay", "{tlog}", "--to", "udp:127.0.0.1:5", "--speed", "0"], "--speed must be > 0"),
])
def test_bad_input_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     argv: list[str], message: str) -> None:
    tlog = _flight(tmp_path, truth=False, seconds=0.2)
    code = _cli([a.replace("{dir}", str(tmp_path)).replace("{tlog}", str(tlog)) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.integration
def test_demo_recording_gives_the_whole_figure_set(tmp_path: Path) -> None:
    from tests.flightlog.test_linkbudget import run_demo_or_skip

    tlog = run_demo_or_skip(tmp_path / "log")
    out = tmp_path / "out"
    assert _cli(["replay", str(tlog.parent), "--out", str(out)]) == 0
    assert {p.name for p in out.glob("*.png")} == ALL_FIGURES
    assert "true D = m_o d + (m_o/m - 1) f - fuzzy term, m_o = " in (out / "summary.md").read_text()


@pytest.mark.integration
def test_verify_passes_on_the_demo_recording_and_fails_when_a_setpoint_is_altered(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Bit for bit: the recorded inputs through a fresh flight core give the same setpoints."""
    import json

    from tests.flightlog.test_linkbudget import run_demo_or_skip

    tlog = run_demo_or_skip(tmp_path / "log")
    assert _cli(["replay", str(tlog), "--verify"]) == 0
    assert "OK" in capsys.readouterr().out
    sidecar = tlog.with_suffix(".jsonl")
    lines = sidecar.read_text().splitlines()
    for i, line in enumerate(lines):
        rec = json.loads(line)
        if rec.get("kind") == "flight_setpoint" and rec.get("cause") == "trigger":
            rec["thrust_norm"] += 1e-6
            lines[i] = json.dumps(rec)
            break
    else:
        pytest.fail("no trigger setpoint recorded")
    sidecar.write_text("\n".join(lines) + "\n")
    assert _cli(["replay", str(tlog), "--verify"]) == 1
    out = capsys.readouterr()
    assert "thrust" in (out.out + out.err)
