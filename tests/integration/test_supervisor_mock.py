"""The safety supervisor over real UDP: `companion run` (a process) against `sitl-mock` (a process).

An over-aggressive config (configs/aggressive_mock.toml: K_1 x 4, K_eta x 5, k_r / 6, no rate
limit) is flown three times: with the supervisor's defaults, with only its tilt checks (the mock
clamps the rates it flies, so the prediction's model holds), and with every limit set huge (no
supervisor).  The last one must really tilt past 45 deg (else the other
two prove nothing); the first two must end in AUTO.LOITER (the mock's own heartbeat, read from
the tlog), exit non-zero with a one-line reason, and the mock's ground truth must stay below
45 deg while the companion is in control (mode OFFBOARD, armed).  Behaviour only: no timing.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import start_mock

ROOT = Path(__file__).resolve().parents[2]
AGGRESSIVE = ROOT / "configs" / "aggressive_mock.toml"
HUGE = 1.0e9
VARIANTS = {
    "supervised": "",
    "tilt_only": (f"[safety]\nsaturation_fraction = 2.0\nmax_error_m = {HUGE}\n"
                  f"divergence_ratio = {HUGE}\nmax_command_rad_s = {HUGE}\n"),
    "unsupervised": (f"[safety]\nmax_tilt_deg = {HUGE}\npredicted_tilt_deg = {HUGE}\n"
                     f"saturation_fraction = 2.0\nmax_error_m = {HUGE}\ndivergence_ratio = {HUGE}\n"
                     f"max_command_rad_s = {HUGE}\n"),
}


def tilt_deg(q_wxyz: list[float]) -> float:
    w, x, y, z = q_wxyz
    n = w * w + x * x + y * y + z * z
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y) / n))))


def last_autopilot_mode(tlog: str) -> tuple[int, int]:
    """(main, sub) of the last HEARTBEAT the mock (system 1, component 1) sent."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(tlog, dialect="common")
    mode = (0, 0)
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        if msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
            mode = ((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
    log.close()
    return mode


@pytest.fixture(scope="module", params=list(VARIANTS))
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    log = tmp_path_factory.mktemp(request.param)
    cfg = log / "flight.toml"
    cfg.write_text(f'extends = "{AGGRESSIVE}"\n{VARIANTS[request.param]}')
    truth = log / "truth.jsonl"
    mock = start_mock("--speed", "2", "--seed", "1", "--truth", str(truth))
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "companion", "run", "--target",
             f"udpin:127.0.0.1:{mock.onboard_remote}", "--config", str(cfg), "--reference",
             "builtin", "--duration", "6", "--log", str(log), "--json"],
            capture_output=True, text=True, timeout=180, env=env, cwd=str(ROOT), check=False)
    finally:
        mock.stop()
    states = [json.loads(line) for line in truth.read_text().splitlines()]
    states = [s for s in states if s.get("kind") == "state"]
    in_control = [s for s in states if s["mode"] == "OFFBOARD" and s["armed"]]
    return {"variant": request.param, "proc": proc,
            "summary": json.loads(proc.stdout.strip().splitlines()[-1]),
            "max_tilt_truth_deg": max(tilt_deg(s["q_wxyz"]) for s in in_control),
            "modes": [s["mode"] for s in states]}


def test_aggressive_config_flips_without_the_supervisor_and_not_with_it(flight: dict) -> None:
    tilt = flight["max_tilt_truth_deg"]
    if flight["variant"] == "unsupervised":
        assert tilt > 45.0, f"the aggressive config only reached {tilt:.1f} deg: proves nothing"
        assert flight["summary"]["safety_trip"] is None
    else:
        assert tilt <= 45.0
        assert flight["summary"]["max_tilt_deg"] <= 45.0


def test_a_trip_ends_in_auto_loiter_with_a_one_line_reason_and_rc_1(flight: dict) -> None:
    if flight["variant"] == "unsupervised":
        pytest.skip("no supervisor")
    proc, s = flight["proc"], flight["summary"]
    assert proc.returncode == 1
    assert s["safety_trip"] is not None and s["offboard_failsafes"] == 0 and not s["landed"]
    assert s["reason"].startswith("safety: ") and s["reason"].endswith(
        "the autopilot holds (AUTO.LOITER)")
    ended = [line for line in proc.stderr.splitlines() if line.startswith("companion: ended:")]
    assert ended == [f"companion: ended: {s['reason']}"]
    assert last_autopilot_mode(s["tlog"]) == (4, 3)  # the mock's heartbeat: AUTO.LOITER
    modes = flight["modes"]
    left = {m for a, m in zip(modes, modes[1:]) if a == "OFFBOARD" and m != "OFFBOARD"}
    assert left == {"HOLD"}
    # the safe setpoint was the last one sent, and the sidecar says why
    records = [json.loads(line) for line in Path(s["sidecar"]).read_text().splitlines()]
    sent = [r for r in records if r.get("kind") == "flight_setpoint"]
    assert sent[-1]["cause"] == "safety" and sent[-1]["omega_frd_rad_s"] == [0.0, 0.0, 0.0]
    notes = [r["text"] for r in records if r.get("kind") == "note" and r.get("note") == "safety"]
    assert len(notes) == 1 and notes[0].startswith(s["reason"].split(";")[0])
