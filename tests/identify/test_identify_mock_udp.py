"""`companion identify --target` as a real process against a real `sitl-mock` process over UDP
on 127.0.0.1: it flies the identification flight and recovers the mock's configured vehicle.

What "known" means here: the mock's rate loop is a pure delay (``vehicle.rate_delay_s``) and a
first-order lag (``vehicle.rate_tau_s``); its thrust is ``thrust_norm x thrust_max_n`` on a
0.53 kg vehicle, so the hover thrust is 0.53 x 9.81 / thrust_max_n.  The identified delay is the
whole loop's (from the newest state sample when a setpoint was sent), so it also holds the
companion's answer time and the mock's scheduling: a few milliseconds on top of the mock's own
delay (one 10 ms physics-and-telemetry tick at most).  Checks behaviour, never wall-clock speed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from companion.config import load_config
from sitl_mock.launch import start_mock
from tests.identify.conftest import ROOT

MOCK_MASS_KG, MOCK_THRUST_MAX_N, G = 0.53, 10.4, 9.81
M_O_KG = 0.45  # configs/identify_mock.toml's nominal mass (mock_case2.toml)
LOOP_ALLOWANCE_S = 0.01  # the loop's own delay beyond the mock's: answer, UDP, one mock tick


def companion(*args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "companion", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env, cwd=str(ROOT), check=False)


def identify_against_mock(tmp: Path, vehicle: dict[str, float]) -> tuple[dict, Path]:
    mock_cfg = tmp / "mock.toml"
    lines = [f'extends = "{ROOT / "configs" / "mock.toml"}"', "[vehicle]"]
    lines += [f"{k} = {v}" for k, v in vehicle.items()]
    mock_cfg.write_text("\n".join(lines) + "\n", encoding="utf-8")
    mock = start_mock("--speed", "2", "--no-target", "--config", str(mock_cfg))
    profile = tmp / "profile.toml"
    try:
        proc = companion("identify", "--target", f"udpin:127.0.0.1:{mock.onboard_remote}",
                         "--config", str(ROOT / "configs" / "identify_mock.toml"),
                         "--out", str(profile), "--log", str(tmp), "--json",
                         "--quiet")
    finally:
        mock.stop()
    assert proc.stdout.strip(), proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert proc.returncode == 0, (result.get("errors"), result.get("flight"), proc.stderr[-2000:])
    return result, profile


@pytest.fixture(scope="module")
def default_mock(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    return identify_against_mock(tmp_path_factory.mktemp("idmock"), {"rate_tau_s": 0.02})


def test_flies_lands_and_recovers_the_default_mock(default_mock: tuple[dict, Path]) -> None:
    r, profile = default_mock
    fl = r["flight"]
    assert fl["landed"] and fl["excitations_done"] and fl["reason"] == "landed and disarmed"
    assert fl["max_tilt_deg"] < 15.0
    assert r["rate_tau_s"] == pytest.approx(0.02, rel=0.1)
    assert 0.0 <= r["rate_delay_s"] <= LOOP_ALLOWANCE_S
    hover = MOCK_MASS_KG * G / MOCK_THRUST_MAX_N
    assert r["hover_thrust_norm"] == pytest.approx(hover, rel=0.1)
    assert r["thrust_scale_n"] == pytest.approx(M_O_KG * G / hover, rel=0.1)
    for axis in ("roll", "pitch"):
        assert r["axes"][axis]["tau_s"] == pytest.approx(0.02, rel=0.1), axis
        assert r["axes"][axis]["r2"] > 0.9, axis
    assert profile.is_file() and "rate_loop_tau_s" in profile.read_text(encoding="utf-8")


def test_the_recorded_flight_gives_the_same_answer_offline(
        default_mock: tuple[dict, Path], tmp_path: Path) -> None:
    r, _ = default_mock
    proc = companion("identify", r["flight"]["tlog"], "--config",
                     str(ROOT / "configs" / "identify_mock.toml"), "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    offline = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("rate_delay_s", "rate_tau_s", "hover_thrust_norm", "thrust_scale_n"):
        assert offline[key] == pytest.approx(r[key], rel=1e-9), key


def test_recovers_a_mock_with_px4_like_delay_and_lag(tmp_path: Path) -> None:
    r, profile = identify_against_mock(tmp_path, {"rate_delay_s": 0.04, "rate_tau_s": 0.06})
    assert r["rate_tau_s"] == pytest.approx(0.06, rel=0.1)
    assert 0.04 <= r["rate_delay_s"] <= 0.04 * 1.1 + LOOP_ALLOWANCE_S
    assert r["hover_thrust_norm"] == pytest.approx(MOCK_MASS_KG * G / MOCK_THRUST_MAX_N, rel=0.1)
    # the profile it wrote is what a flight config extends (companion/config.py accepts it)
    flight_cfg = tmp_path / "flight.toml"
    text = (ROOT / "configs" / "mock_case2.toml").read_text(encoding="utf-8")
    text = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("rate_loop_tau_s", "thrust_max_n")))
    flight_cfg.write_text(f'extends = "{profile.name}"\n{text}\n', encoding="utf-8")
    cfg = load_config(flight_cfg)
    assert cfg.vehicle.rate_delay_s == pytest.approx(r["rate_delay_s"], rel=1e-3)
    assert cfg.vehicle.rate_loop_tau_s == pytest.approx(r["rate_tau_s"], rel=1e-3)
