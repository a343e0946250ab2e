"""A real ``sitl-mock --config configs/mock_px4sih.toml`` process over UDP, in lockstep.

A pymavlink-encoded client owns the clock (SYSTEM_TIME), climbs in OFFBOARD, then steps the
pitch-rate command: the mock's truth shows the command in effect ``rate_delay_s`` later (to the
4 ms of its control period), the telemetry's pitch rate answers no earlier, and the position on
the wire is the estimate, not the truth.
"""

from __future__ import annotations

import json
import math
import socket
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Decoder, Encoder
from sitl_mock.config import load_config
from sitl_mock.launch import start_mock

from .test_config import MOCK_TOML

pytestmark = pytest.mark.integration
PX4SIH_TOML = MOCK_TOML.parent / "mock_px4sih.toml"
T_STEP_S = 3.0  # when the pitch-rate step is sent, simulated s
CONTROL_DT_S = 0.004  # the mock's control period (cascade.control_dt_s)


def _fly(tmp_path: Path) -> tuple[list[dict], list[tuple[float, float]], list[tuple]]:
    cfg_path = tmp_path / "px4sih_1khz.toml"
    cfg_path.write_text(f'extends = "{PX4SIH_TOML}"\n[truth]\nrate_hz = 1000.0\n')
    truth = tmp_path / "truth.jsonl"
    mock = start_mock("--config", str(cfg_path), "--lockstep", "--no-target", "--truth",
                      str(truth))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", mock.onboard_remote))
    sock.settimeout(0.2)
    enc, dec = Encoder(255, 190), Decoder()
    dest = ("127.0.0.1", mock.onboard_port)
    pitch_rates: list[tuple[float, float]] = []  # (time_boot_ms s, ATTITUDE pitchspeed)
    positions: list[tuple] = []  # (time_boot_ms s, x, y, z)

    def send(msg) -> None:
        sock.sendto(enc.encode(msg), dest)

    def step_to(t_s: float) -> None:
        send(mavlink.MAVLink_system_time_message(0, round(t_s * 1000)))
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                continue
            done = False
            for m in dec.decode_datagram(data):
                kind = m.get_type()
                if kind == "ATTITUDE":
                    pitch_rates.append((m.time_boot_ms * 1e-3, m.pitchspeed))
                    done = done or m.time_boot_ms >= round(t_s * 1000) - 10
                elif kind == "LOCAL_POSITION_NED":
                    positions.append((m.time_boot_ms * 1e-3, m.x, m.y, m.z))
            if done:
                return
        raise AssertionError(f"mock did not reach t = {t_s}")

    def rates(q: float, thrust: float) -> None:
        send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0],
                                                         0.0, q, 0.0, thrust))

    try:
        t = 0.0
        for k in range(80):  # 4 s at 20 Hz: stream, arm at 0.5 s, OFFBOARD at 1 s, climb
            stepped = t >= T_STEP_S - 1e-9
            rates(0.3 if stepped else 0.0, 0.6)
            if k == 10:
                send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, *[math.nan] * 6))
            if k == 20:
                send(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0,
                                                          *[math.nan] * 4))
            t = round(t + 0.05, 6)
            step_to(t)
    finally:
        sock.close()
        mock.stop()
    states = [r for r in map(json.loads, truth.read_text().splitlines()) if r["kind"] == "state"]
    return states, pitch_rates, positions


def test_rate_step_takes_effect_rate_delay_s_later_and_telemetry_is_the_estimate(
        tmp_path: Path) -> None:
    delay_s = load_config(PX4SIH_TOML).vehicle.rate_delay_s
    states, pitch_rates, positions = _fly(tmp_path)
    assert states[-1]["mode"] == "OFFBOARD" and not states[-1]["on_ground"]
    # the truth: the command in effect steps once, rate_delay_s after the setpoint arrived
    before = [s for s in states if s["t_s"] < T_STEP_S + delay_s - 1e-6]
    after = [s for s in states if s["t_s"] >= T_STEP_S + delay_s + CONTROL_DT_S + 0.001]
    assert before and after
    assert all(s["rate_cmd_frd_rad_s"][1] == 0.0 for s in before)
    assert all(s["rate_cmd_frd_rad_s"][1] == pytest.approx(0.3) for s in after)
    t_autopilot = next(s["t_s"] for s in states if s["omega_cmd_frd_rad_s"][1] > 0.0)
    t_effect = next(s["t_s"] for s in states if s["rate_cmd_frd_rad_s"][1] > 0.0)
    assert t_effect - t_autopilot == pytest.approx(delay_s, abs=0.0015)
    # the wire: the pitch rate answers after the delay (its in-flight noise is 0.05 rad/s std)
    moving = [t for t, q in pitch_rates if q > 0.25]
    assert moving and moving[0] >= T_STEP_S + delay_s
    # and the position it reports is the estimate: close to the truth, not equal to it
    truth_at = {round(s["t_s"], 3): s["p_ned_m"] for s in states}
    diffs = [math.dist(p[1:], truth_at[round(p[0], 3)]) for p in positions
             if round(p[0], 3) in truth_at and p[0] > 1.5]
    assert diffs and min(diffs) > 1e-4 and max(diffs) < 1.0
