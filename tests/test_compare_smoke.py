"""benchmarks/compare.py end to end, short: two methods against real mocks on free ports."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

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
