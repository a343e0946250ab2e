"""``--lockstep``: the client owns simulated time (SYSTEM_TIME), so a flight is reproducible.

The same scripted client flies two mock processes (disturbance (41) on, same seed); the two
ground-truth files hold identical states, whatever the machine's load.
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
from sitl_mock.launch import start_mock

pytestmark = pytest.mark.integration


def _fly(truth: Path) -> list[dict]:
    mock = start_mock("--lockstep", "--no-target", "--truth", str(truth))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", mock.onboard_remote))
    sock.settimeout(0.2)
    enc, dec = Encoder(255, 190), Decoder()
    dest = ("127.0.0.1", mock.onboard_port)

    def send(msg) -> None:
        sock.sendto(enc.encode(msg), dest)

    def step_to(t_s: float) -> None:
        """Advance the mock to t_s and wait until its telemetry says it got there."""
        send(mavlink.MAVLink_system_time_message(0, int(round(t_s * 1000))))
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            try:
                data, _ = sock.recvfrom(65535)
            except socket.timeout:
                continue
            for m in dec.decode_datagram(data):
                if m.get_type() == "ATTITUDE" and m.time_boot_ms >= round(t_s * 1000) - 10:
                    return
        raise AssertionError(f"mock did not reach t = {t_s}")

    def rates(thrust: float) -> None:
        send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0],
                                                         0.0, 0.1, 0.0, thrust))

    def command(cmd: int, *p: float) -> None:
        q = list(p) + [math.nan] * (7 - len(p))
        send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *q))

    try:
        t = 0.0
        for k in range(60):  # 3 s at 20 Hz: stream, arm at 0.5 s, offboard at 1 s
            rates(0.65)
            if k == 10:
                command(400, 1)
            if k == 20:
                command(176, 1, 6, 0)
            t += 0.05
            step_to(t)
    finally:
        sock.close()
        mock.stop()
    return [json.loads(line) for line in truth.read_text().splitlines()]


def test_lockstep_flights_are_identical(tmp_path: Path) -> None:
    a = _fly(tmp_path / "a.jsonl")
    b = _fly(tmp_path / "b.jsonl")
    states_a = [r for r in a if r["kind"] == "state"]
    states_b = [r for r in b if r["kind"] == "state"]
    assert len(states_a) >= 295
    assert states_a == states_b
    assert states_a[-1]["mode"] == "OFFBOARD" and states_a[-1]["p_ned_m"][2] < -0.5
