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


def _track_steps_per_s(sidecar: Path) -> float:
    t = [r["t_s"] for r in map(json.loads, sidecar.read_text(encoding="utf-8").splitlines())
         if r.get("k") == "step" and r["signals"].get("phase") == "track"]
    return (len(t) - 1) / (t[-1] - t[0])


@pytest.mark.slow
def test_the_bridge_steps_at_its_rate_above_the_loop_s_100_hz_timer(tmp_path: Path) -> None:
    """[predictor] bridge_hz above 100 was held to 90-125 steps/s by the loop's 10 ms timer
    (flightloop.TICK_S): between state samples the controller steps only at wake-ups.  Now the
    timer wakes at the bridge's rate.  On a perfect link with the downlink planned for a SiK
    radio (23 Hz of state), 250 steps/s track closer than 100 (4 seeds: 0.045 against 0.058 m;
    through sik57600 itself the faster bridge trips: docs/link-emulator.md)."""
    profile = tmp_path / "perfect.toml"
    profile.write_text(f'extends = "{ROOT / "configs" / "links" / "sik57600.toml"}"\n'
                       "[link]\ncapacity_bytes_s = 100000\nautopilot_data_rate_bytes_s = 50000\n"
                       "[uplink]\nlatency_ms = 0.0\njitter_ms = 0.0\nloss = 0.0\n"
                       "[downlink]\nlatency_ms = 0.0\njitter_ms = 0.0\nloss = 0.0\n",
                       encoding="utf-8")
    got = {}
    for hz in (100, 250):
        cfg_path = tmp_path / f"b{hz}.toml"
        cfg_path.write_text(f'extends = "{ROOT / "configs" / "mock_case2_sik.toml"}"\n'
                            "[link]\ncapacity_bytes_s = 5760.0\n"
                            f"[predictor]\nbridge_hz = {hz}.0\n", encoding="utf-8")
        s, ok = fly_linked(str(profile), cfg=load_config(cfg_path), duration_s=6.0, seed=1,
                           log_dir=tmp_path, stem=f"b{hz}")
        assert ok and s["landed"], s["reason"]
        assert s["downlink_plan"]["state_hz"] < 30.0  # sparse state: the bridge does the work
        got[hz] = (_track_steps_per_s(Path(s["sidecar"])), s["rmse_true_ep_m"])
    assert 80.0 < got[100][0] <= 101.0
    assert got[250][0] > 150.0, got
    assert got[250][1] < got[100][1], got
