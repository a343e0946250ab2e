"""Issue 13 item 3 over real UDP: the mock sends its state at 10 Hz, the companion steps the
controller at 100 Hz on the predictor's bridge ([predictor] bridge_hz), tracks, lands, and the
recorded inputs (ClockTick included) re-run to the same setpoints."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _companion(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=240, env=env, cwd=str(cwd), check=False)


@pytest.mark.integration
def test_ten_hz_state_bridged_flight_tracks_lands_and_reruns(tmp_path: Path) -> None:
    cfg = tmp_path / "bridged.toml"
    cfg.write_text(f'extends = "{ROOT / "configs" / "mock_case2.toml"}"\n'
                   "[flight]\nstate_stream_hz = 10.0\n"
                   '[predictor]\nkind = "smith"\nbridge_hz = 100.0\n')
    proc = _companion("demo", "--config", str(cfg), "--duration", "8", "--json", "--quiet",
                      "--log", str(tmp_path / "log"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["landed"] and s["offboard_failsafes"] == 0
    # measured (15 s, load ~7): 0.053 m true error at 6.6 setpoints/s; a 10 Hz state without the
    # bridge is refused by the config (the controller's dt would be 100 ms)
    assert s["rmse_true_ep_m"] is not None and s["rmse_true_ep_m"] < 0.12, s
    tlog = next((tmp_path / "log").glob("*.tlog"))
    side = tlog.with_suffix(".jsonl")
    ticks = sum(1 for line in side.open() if '"ClockTick"' in line)
    steps = sum(1 for line in side.open() if line.startswith('{"k":"step"') or '"k": "step"' in line)
    assert ticks > 200 and steps > 5 * 8 * 10  # far more control steps than state samples
    verify = _companion("replay", str(tlog), "--verify", cwd=tmp_path)
    assert verify.returncode == 0 and "verify: OK" in verify.stdout, verify.stdout + verify.stderr


def test_slow_state_without_the_bridge_is_refused(tmp_path: Path) -> None:
    from companion.config import ConfigError, load_config

    cfg = tmp_path / "slow.toml"
    cfg.write_text(f'extends = "{ROOT / "configs" / "mock_case2.toml"}"\n'
                   "[flight]\nstate_stream_hz = 10.0\n")
    with pytest.raises(ConfigError, match="bridge_hz"):
        load_config(cfg)


@pytest.mark.integration
def test_demo_over_a_200_ms_round_trip_with_the_radio_config(tmp_path: Path) -> None:
    """Issue 13: configs/mock_case2_radio.toml (predictor on the TIMESYNC clock, bridged)
    flies `companion demo --link delay100` (100 ms each way) and lands; the default config
    saturates the rates there before tracking (measured)."""
    proc = _companion("demo", "--link", "delay100", "--config", str(ROOT / "configs" /
                      "mock_case2_radio.toml"), "--duration", "8", "--json", "--quiet",
                      "--log", str(tmp_path / "log"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["landed"] and s["offboard_failsafes"] == 0
    # measured (20 s): 0.055 m true error, RTT median 203 ms as TIMESYNC estimated it
    assert s["rmse_true_ep_m"] is not None and s["rmse_true_ep_m"] < 0.15, s
    assert 150.0 < s["rtt_ms"]["median"] < 260.0


def test_demo_link_gives_the_plan_the_radios_capacity_and_the_target_reports() -> None:
    from companion.config import load_config
    from companion.demo import TARGET_FRAME_B, TARGET_RATE_HZ
    from companion.demo_cli import _link_capacity_from
    from companion.linkemu.profile import load_profile

    radio = load_config(ROOT / "configs" / "mock_case2_radio.toml")
    sik = load_profile("sik57600")
    cfg = _link_capacity_from(sik, radio, TARGET_FRAME_B["local_position_ned"] * TARGET_RATE_HZ)
    assert cfg.link.capacity_bytes_s == 5760.0 and cfg.link.other_downlink_bytes_s == 800.0
    plain = load_config(ROOT / "configs" / "mock_case2.toml")  # no [link] share: no plan
    assert _link_capacity_from(sik, plain, 2100.0).link.capacity_bytes_s == 0.0
