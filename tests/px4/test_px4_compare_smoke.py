"""``benchmarks/compare.py --autopilot px4`` end to end, short: event and position_20 against
their own real PX4 SITL (SIH) each, with the observer's SIH truth beside them.

Real processes over real UDP in private network namespaces (tests/px4/sitl.py), PX4 at
``--speed 1`` as the other PX4 tests, 6 s of tracking (1 s of metrics window after the 5 s
settle): it checks the machinery, not the tuning.  (At ``--speed 4`` a fresh-clone CI run, the
other xdist worker busy, ended with PX4 itself starved: "No valid data from Baro 0 / Compass 0",
"Failsafe: blind land", position_20 never at its take-off altitude.)  position_20 (PX4's own position controller) must fly, stream 20
setpoints per PX4 second and get every metric, against PX4's estimate and SIH's truth; the
companion's row must be there with its reason, and its metrics when it flew (configs/px4_sitl.toml
is being re-tuned for PX4).  Skipped with one line without PX4 (tests/px4/conftest.py).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from typing import Any

import pytest

from tests.px4.sitl import ROOT

pytestmark = [pytest.mark.integration, pytest.mark.px4]

METRICS = ("rmse_est_m", "max_est_m", "rmse_true_m", "max_true_m", "est_vs_true_rms_m",
           "setpoints_per_s", "bytes_per_s", "uplink_bytes_per_s", "max_tilt_deg",
           "max_tilt_true_deg")


def _finite(row: dict[str, Any], key: str) -> float:
    x = row.get(key)
    assert isinstance(x, float) and math.isfinite(x), (key, x, row.get("reason"))
    return x


def test_compare_px4_rows_have_estimate_and_truth_metrics(tmp_path: Any) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--autopilot", "px4",
         "--methods", "event,position_20", "--duration", "6", "--speed", "1", "--json",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=900, cwd=str(ROOT))
    assert proc.stdout.strip(), f"no JSON (rc {proc.returncode}):\n{proc.stderr[-3000:]}"
    doc = json.loads(proc.stdout)
    assert doc["run"]["autopilot"] == "px4" and doc["run"]["speed"] == 1.0
    assert proc.returncode == (0 if all(doc[m]["ok"] for m in ("event", "position_20")) else 1)

    pos = doc["position_20"]
    assert pos["ok"], pos.get("reason")
    for key in METRICS:
        _finite(pos, key)
    assert 18.5 <= pos["setpoints_per_s"] <= 20.5  # 20 Hz of PX4's clock (its ticks are 8-12 ms)
    assert pos["bytes_per_s"] == pytest.approx(pos["setpoints_per_s"] * pos["setpoint_frame_bytes"])
    assert pos["rmse_est_m"] < 5.0 and pos["max_tilt_true_deg"] < 45.0  # it flew, upright
    off = pos["truth_offset_ned_m"]
    assert len(off) == 3 and all(math.isfinite(x) and abs(x) < 3.0 for x in off)
    assert pos["est_vs_true_rms_m"] < 1.5  # truth and estimate are in one frame, on one clock

    ev = doc["event"]
    assert isinstance(ev.get("reason"), str) and ev["reason"]
    assert "companion" in ev  # the companion's own summary figures are carried along
    if ev["ok"]:
        for key in METRICS:
            _finite(ev, key)
        assert ev["setpoints_per_s"] > 0
        assert math.isfinite(doc["headline"]["event_bytes_over_position_20"])


def test_compare_px4_through_the_sik_emulator_limits_px4_to_the_radio(tmp_path: Any) -> None:
    """``--link sik57600``: PX4 (real time) behind a link emulator in its namespace, its onboard
    link restarted at the radio's 2880 B/s as on a TELEM port (benchmarks/compare_px4_link.py):
    PX4 then offers the radio no more than that, the position baseline flies through it, and
    the row gets the emulator's counts and the link share."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compare.py"), "--autopilot", "px4",
         "--link", "sik57600", "--methods", "position_20", "--duration", "6", "--speed", "1",
         "--json", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=900, cwd=str(ROOT))
    assert proc.stdout.strip(), f"no JSON (rc {proc.returncode}):\n{proc.stderr[-3000:]}"
    doc = json.loads(proc.stdout)
    assert doc["run"]["link"] == "sik57600"
    pos = doc["position_20"]
    assert pos["ok"], pos.get("reason")
    rep = pos["link_emulator"]
    assert rep is not None and rep["profile"] == "sik57600", pos.get("reason")
    offered_b_s = rep["downlink"]["received_bytes"] / rep["duration_s"]
    assert 500.0 < offered_b_s <= 2880.0 * 1.1  # PX4 SITL alone streams 23 kB/s on this link
    assert 0.0 < pos["link_share"] < 1.0
    # the baseline is clocked on PX4's timed telemetry, which PX4 thins to fit 2880 B/s:
    # measured 11 setpoints/s (20 on loopback)
    assert 5.0 <= pos["setpoints_per_s"] <= 20.5
    bar = doc["headline"]["px4_link_bar"]
    assert bar["link"] == "sik57600" and bar["event_within_bar"] is False  # no event row here
