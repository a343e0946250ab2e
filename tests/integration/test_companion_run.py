"""`companion run` as a real process against a real `sitl-mock` process over UDP on 127.0.0.1.

Checks behaviour only (never wall-clock speed): take-off, tracking, landing, disarm, zero
failsafes, and that the tlog parses with pymavlink's own reader and holds exactly the
setpoints the companion transmitted.  The mock runs 2x faster than real time (at 5x an OS
scheduling hiccup of 20 ms on a loaded machine is 0.1 s of simulated flight without control, so
the tracking error bound below is loose: it catches a broken loop, not a busy machine).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import free_udp_ports, start_mock

ROOT = Path(__file__).resolve().parents[2]


def companion(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env, cwd=str(ROOT), check=False)


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict:
    log = tmp_path_factory.mktemp("flight")
    truth = log / "truth.jsonl"
    mock = start_mock("--speed", "2", "--seed", "1", "--truth", str(truth),
                      "--target-rate", "20", "--target-noise", "0.005")
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--duration", "6", "--log", str(log), "--json")
    finally:
        mock.stop()
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    states = [json.loads(line) for line in truth.read_text().splitlines()]
    states = [s for s in states if s.get("kind") == "state"]
    return {"summary": summary, "truth": states, "stderr": proc.stderr}


def test_takes_off_tracks_lands_and_disarms_without_failsafe(flight: dict) -> None:
    s, truth = flight["summary"], flight["truth"]
    assert s["landed"] is True and s["offboard_failsafes"] == 0
    assert s["reason"] == "landed and disarmed"
    assert s["tracking_s"] >= 6.0 - 0.02
    assert s["rmse_ep_m"] is not None and s["rmse_ep_m"] < 0.3
    assert max(-x["p_ned_m"][2] for x in truth) > 1.5  # took off (reference at 1.5..2.5 m)
    assert "OFFBOARD" in {x["mode"] for x in truth}
    assert truth[-1]["armed"] is False and truth[-1]["on_ground"] is True
    modes = [x["mode"] for x in truth]
    after_offboard = {m for i, m in enumerate(modes) if i and modes[i - 1] == "OFFBOARD" and m != "OFFBOARD"}
    assert after_offboard <= {"LAND"}, after_offboard  # left OFFBOARD only for our AUTO.LAND


def test_tlog_holds_exactly_the_transmitted_setpoints(flight: dict) -> None:
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    s = flight["summary"]
    log = mavutil.mavlink_connection(s["tlog"], dialect="common")
    setpoints = []
    while (msg := log.recv_match(type="SET_ATTITUDE_TARGET")) is not None:
        setpoints.append(msg)
    log.close()
    assert len(setpoints) == s["setpoints_sent"] == s["setpoints_transmitted"]
    assert all(m.type_mask == 128 for m in setpoints)
    decided = [json.loads(line) for line in Path(s["sidecar"]).read_text().splitlines()]
    decided = [r for r in decided if r.get("kind") == "flight_setpoint"]
    assert len(decided) == len(setpoints)
    for m, r in zip(setpoints, decided):  # float32 on the wire
        assert m.thrust == pytest.approx(r["thrust_norm"], abs=1e-6)
        assert m.body_roll_rate == pytest.approx(r["omega_frd_rad_s"][0], abs=1e-5)


def test_sidecar_inputs_rerun_through_the_flight_core_to_the_same_setpoints(flight: dict) -> None:
    from companion.flight import load_recorded_flight, rerun

    cfg, options, inputs, decided = load_recorded_flight(flight["summary"]["sidecar"])
    assert [r["seq"] for r in inputs] == list(range(len(inputs)))
    assert options.duration_s == 6.0 and cfg.vehicle.thrust_max_n == 10.4
    again = rerun(cfg, options, inputs)
    assert len(again) == len(decided) == flight["summary"]["setpoints_sent"]
    for (seq, a), r in zip(again, decided):  # bit for bit
        assert seq == r["seq"] and a.cause == r["cause"]
        assert a.thrust_norm == r["thrust_norm"] and list(a.omega_frd_rad_s) == r["omega_frd_rad_s"]


def test_bad_url_is_a_one_line_error() -> None:
    proc = companion("run", "--target", "tcp:nowhere", timeout_s=60)
    assert proc.returncode != 0
    assert proc.stderr.strip().count("\n") == 0 and "bad link URL" in proc.stderr


def test_busy_port_is_a_one_line_error() -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{sock.getsockname()[1]}", timeout_s=60)
    finally:
        sock.close()
    assert proc.returncode != 0
    assert proc.stderr.strip().count("\n") == 0 and "already in use" in proc.stderr


def test_no_autopilot_within_the_timeout_is_a_one_line_error(tmp_path: Path) -> None:
    text = (ROOT / "configs" / "mock_case2.toml").read_text()
    cfg = tmp_path / "quick.toml"
    cfg.write_text(text.replace("connect_timeout_s = 10.0", "connect_timeout_s = 1.0"))
    port = free_udp_ports(1)[0]
    proc = companion("run", "--target", f"udpin:127.0.0.1:{port}", "--config", str(cfg),
                     "--log", str(tmp_path / "flights"), "--quiet", timeout_s=60)
    assert proc.returncode != 0
    assert proc.stderr.strip().count("\n") == 0 and "no autopilot heartbeat" in proc.stderr
    assert not (tmp_path / "flights").exists()  # no empty .tlog (nor sidecar, nor folder) left


def test_ctrl_c_in_flight_lands_and_waits_for_the_disarm(tmp_path: Path) -> None:
    import signal

    mock = start_mock("--speed", "2", "--seed", "2")
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion", "run", "--target",
         f"udpin:127.0.0.1:{mock.onboard_remote}", "--duration", "100", "--log", str(tmp_path),
         "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
    seen: list[str] = []  # what it said before the interrupt, for the failure message
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # progress lines; interrupt once it is in the air
            seen.append(line)
            if "take-off altitude reached" in line:
                proc.send_signal(signal.SIGINT)
                break
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        mock.stop()
    summary = json.loads(out.strip().splitlines()[-1])
    said = "".join(seen[-20:]) + err[-2000:]
    assert proc.returncode == 130, f"reason: {summary.get('reason')}\n{said}"  # interrupted: landed, but not the planned flight
    assert summary["landed"] is True and summary["offboard_failsafes"] == 0
    assert summary["interrupted"] is True


def test_target_on_its_own_link_and_clock_is_tracked(tmp_path: Path) -> None:
    """--reference-link: FOLLOW_TARGET from a separate sender whose clock is 1000 s ahead."""
    import threading
    import time

    import numpy as np

    from sitl_mock.config import default_config
    from sitl_mock.target import TargetSystem

    speed = 2.0
    # the target below runs on the wall clock, so the mock must too: with its default stall
    # cap the simulated world would slow down under the target's feet
    mock = start_mock("--speed", f"{speed:g}", "--seed", "3", "--no-target", "--max-catch-up", "0")
    ref_port = free_udp_ports(1)[0]
    stop = threading.Event()

    def sender() -> None:
        cfg = default_config()
        target = TargetSystem(cfg.target, cfg.home, np.random.default_rng(0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            t0 = time.monotonic()
            while not stop.is_set():
                for datagram in target.advance((time.monotonic() - t0) * speed + 1000.0):
                    sock.sendto(datagram, ("127.0.0.1", ref_port))
                time.sleep(0.005)

    thread = threading.Thread(target=sender, daemon=True)
    thread.start()
    try:
        proc = companion("run", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--reference-link", f"udpin:127.0.0.1:{ref_port}", "--duration", "6",
                         "--log", str(tmp_path), "--json", "--quiet")
    finally:
        stop.set()
        mock.stop()
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["landed"] is True and s["offboard_failsafes"] == 0
    assert s["reports_used"] > 50 and s["tracking_s"] >= 6.0 - 0.02
    assert s["rmse_ep_m"] is not None and s["rmse_ep_m"] < 0.3
