"""benchmarks/sik_tdm_wait.py: one offered traffic through both SiK profiles of the emulator."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from sik_tdm_wait import main, offered_traffic, profile_delays  # noqa: E402


def test_the_profile_side_carries_the_emulator_s_deliveries() -> None:
    traffic = offered_traffic(5.0, np.random.default_rng(3))
    up, down = profile_delays(traffic, "sik57600", seed=3)
    offered_up = sum(1 for _, d, _ in traffic if d == 0)
    offered_down = len(traffic) - offered_up
    # 1 % loss each way, no queue overflow at this load
    assert 0.95 * offered_up <= len(up) <= offered_up
    assert 0.95 * offered_down <= len(down) <= offered_down
    assert min(up) > 0.010 and max(up) < 0.010 + 0.080 + 0.050  # latency + jitter + air/queue


def test_the_script_puts_both_profiles_side_by_side(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--seconds", "10", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["tdm_timing_air_speed_64"]["round_ms"] == pytest.approx(235.1)
    drawn, tdm = doc["rows"]["sik57600"]["uplink"], doc["rows"]["sik57600_tdm"]["uplink"]
    assert drawn["max_ms"] < 10 + 80 + 30  # the profile's latency + jitter + air
    assert tdm["max_ms"] < 235.1 + 30  # at most a round and a packet
    assert main(["--seconds", "5"]) == 0
    out = capsys.readouterr().out
    assert out.count("| sik57600 |") == 2 and out.count("| sik57600_tdm |") == 2
