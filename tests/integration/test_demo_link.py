"""`companion demo --link NAME`: the demo flies through a real `companion link-emulator` child
(real UDP, real MAVLink) and its summary carries the emulator's counts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.integration
def test_demo_flies_through_the_wifi_link_emulator(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--link", "wifi", "--duration", "3",
         "--log", str(tmp_path), "--json", "--quiet"],
        capture_output=True, text=True, timeout=240, cwd=str(ROOT))
    assert proc.returncode == 0, (proc.stdout[-1500:], proc.stderr[-1500:])
    summary = json.loads(proc.stdout)
    assert summary["landed"] and summary["offboard_failsafes"] == 0
    emu = summary["link_emulator"]
    assert emu["profile"] == "wifi" and emu["seed"] == 1
    up, down = emu["uplink"], emu["downlink"]
    # everything the companion sent went through the emulator (no direct path to the mock)
    assert up["received"] > 0 and down["received"] > 1000
    for c in (up, down):
        assert c["received"] == c["carried"] + c["dropped_total"] + c["pending"]
    assert summary["bytes_sent"] == up["received_bytes"]
    assert 2.0 <= down["mean_delay_ms"] <= 5.0 + 1.0  # latency 2 ms + U(0, 3 ms), in order
    assert summary["mock_counters"] is not None


def test_demo_refuses_an_unknown_link_in_one_line(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--link", "nope", "--log", str(tmp_path)],
        capture_output=True, text=True, timeout=60, cwd=str(ROOT))
    assert proc.returncode == 2 and "no link profile 'nope'" in proc.stderr
    assert "Traceback" not in proc.stderr
