"""`companion demo --config`: the link profile flies the same mission, and its sidecar records
the merged config (``extends`` resolved), so a replay re-runs exactly what flew."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from companion.config import load_config
from companion.flight import load_recorded_flight

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.integration
def test_demo_flies_the_link_profile_and_records_its_merged_config(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--config", "configs/mock_case2_lowrate.toml",
         "--duration", "3", "--speed", "4", "--log", str(tmp_path), "--json", "--quiet"],
        capture_output=True, text=True, timeout=180, cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert summary["landed"] and summary["offboard_failsafes"] == 0
    cfg, _options, inputs, setpoints = load_recorded_flight(Path(summary["sidecar"]))
    want = load_config(ROOT / "configs" / "mock_case2_lowrate.toml")
    assert cfg.gains == want.gains and cfg.trigger == want.trigger
    assert cfg.conditioning.smoother_hz == 0.7 and cfg.trigger.y == 0.3
    assert inputs and setpoints
