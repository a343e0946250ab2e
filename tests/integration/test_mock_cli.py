"""The ``sitl-mock`` command line: clear one-line errors, --duration, the ground-truth file."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import ROOT, free_udp_ports

pytestmark = pytest.mark.integration


def run_cli(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "sitl_mock", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env, cwd=str(ROOT))


def test_busy_port_is_a_one_line_error() -> None:
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    gcs, = free_udp_ports(1)
    try:
        res = run_cli("--bind", "127.0.0.1", "--onboard-port", str(port), "--gcs-port", str(gcs),
                      "--duration", "1")
    finally:
        busy.close()
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "already in use" in lines[0] and str(port) in lines[0]
    assert "Traceback" not in res.stderr


def test_bad_config_is_a_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "configs" / "mock.toml").read_text().replace(
        "mass_kg = 0.53", "mass_kg = -1.0"))
    res = run_cli("--config", str(bad))
    assert res.returncode == 2
    assert "plant.mass_kg" in res.stderr and str(bad) in res.stderr
    assert "Traceback" not in res.stderr


def test_duration_stops_by_itself_and_writes_the_truth(tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    ob, gcs, r1, r2 = free_udp_ports(4)
    res = run_cli("--bind", "127.0.0.1", "--onboard-port", str(ob), "--gcs-port", str(gcs),
                  "--onboard-remote", f"127.0.0.1:{r1}", "--gcs-remote", f"127.0.0.1:{r2}",
                  "--speed", "4", "--duration", "2", "--truth", str(truth),
                  "--status-interval", "0", "--config", str(ROOT / "configs" / "mock.toml"))
    assert res.returncode == 0, res.stderr
    records = [json.loads(line) for line in truth.read_text().splitlines()]
    header, states, end = records[0], records[1:-1], records[-1]
    assert header["kind"] == "header" and header["mass_kg"] == 0.53
    assert header["thrust_max_n"] == 10.4 and header["disturbance"] is True
    assert end["kind"] == "end" and end["t_s"] == pytest.approx(2.0, abs=0.01)
    assert 195 <= len(states) <= 202  # 100 Hz of simulated time
    s = states[-1]
    for key in ("t_s", "p_ned_m", "v_ned_m_s", "q_wxyz", "d_ned_m_s2", "thrust_n", "mode",
                "target_p_ned_m"):
        assert key in s
    assert any(abs(x) > 0 for st in states for x in st["d_ned_m_s2"])  # disturbance (41) on
