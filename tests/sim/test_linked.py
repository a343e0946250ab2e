"""companion.sim.linked: the demo's flight through an emulated radio, in one process, on a
virtual clock (the mock, the radio channel and the companion's FlightLoop, real MAVLink bytes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from companion.config import load_config
from companion.sim.linked import fly_linked

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_a_virtual_flight_through_delay100_lands_and_repeats_bit_for_bit(tmp_path: Path) -> None:
    first, ok = fly_linked("delay100", duration_s=5.0, seed=3, log_dir=tmp_path, stem="a")
    assert ok and first["landed"] and first["offboard_failsafes"] == 0
    assert first["rmse_true_ep_m"] is not None and first["rmse_true_ep_m"] < 0.10
    assert first["link_delay_ms"]["median"] == pytest.approx(100.0, abs=2.0)  # as TIMESYNC sees it
    assert first["link_emulator"]["profile"] == "delay100"
    again, _ = fly_linked("delay100", duration_s=5.0, seed=3, log_dir=tmp_path, stem="b")
    keys = ("rmse_true_ep_m", "setpoints_sent", "bytes_sent", "virtual_s")
    assert {k: again[k] for k in keys} == {k: first[k] for k in keys}


@pytest.mark.slow
def test_an_attitude_stream_out_of_phase_with_the_position_flies(tmp_path: Path) -> None:
    """Issue 13: in these flights the mock's ATTITUDE_QUATERNION runs 31 ms behind its
    LOCAL_POSITION_NED.  Taken as the position's (as before), the radio flight through a
    constant 50 ms downlink tripped its supervisor in 2 of 4 seeds (this one: seed 2, body
    rates at the limit); carried to the position's instant (predictor.attitude_at_sample) 4 of 4
    landed at 0.062-0.075 m (15 s of tracking; 6 profiles x 4 seeds: 24 of 24 landed, 19 without)."""
    profile = tmp_path / "down50.toml"
    profile.write_text(f'extends = "{ROOT / "configs" / "links" / "sik57600.toml"}"\n'
                       "[uplink]\njitter_ms = 0.0\n[downlink]\njitter_ms = 0.0\n"
                       "latency_ms = 50.0\n", encoding="utf-8")
    radio = load_config(ROOT / "configs" / "mock_case2_radio.toml")  # not the SiK one
    s, ok = fly_linked(str(profile), cfg=radio, duration_s=6.0, seed=2, log_dir=tmp_path,
                       stem="d50")
    assert ok and s["landed"], s["reason"]
    assert s["rmse_true_ep_m"] is not None and s["rmse_true_ep_m"] < 0.10


@pytest.mark.slow
def test_companion_demo_virtual_prints_the_demo_summary(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "companion", "demo", "--link", "delay100",
                          "--virtual", "--duration", "3", "--json", "--log", str(tmp_path)],
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    s = json.loads(out.stdout.strip().splitlines()[-1])
    assert s["landed"] and s["link_emulator"]["profile"] == "delay100"
    assert Path(s["sidecar"]).exists() and Path(s["truth"]).exists()


def test_virtual_needs_a_link() -> None:
    out = subprocess.run([sys.executable, "-m", "companion", "demo", "--virtual"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 2 and "--link" in out.stderr
