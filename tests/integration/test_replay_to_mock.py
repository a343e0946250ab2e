"""``companion replay --to`` aimed at a live mock's autopilot port (real UDP, real processes).

Issue 14 item 3: a replay re-sent the recorded arm and OFFBOARD commands and setpoints, and the
mock took off. By default it must hold back every command / SET_* frame (and say how many);
``--allow-commands`` keeps the old behaviour.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import ROOT, start_mock
from tests.flightlog.test_linkbudget import run_demo_or_skip

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def recorded_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real flight of ``companion demo`` (mock at 10x, 2 s of tracking)."""
    return run_demo_or_skip(tmp_path_factory.mktemp("demo"))


def _armed_ever(truth: Path) -> bool:
    states = [json.loads(line) for line in truth.read_text().splitlines() if '"kind":"state"' in line]
    assert states, "the mock wrote no truth states"
    return any(s["armed"] for s in states)


@pytest.mark.parametrize("allow", [False, True], ids=["default", "allow-commands"])
def test_replay_at_an_autopilot_port_commands_it_only_when_allowed(
        recorded_flight: Path, tmp_path: Path, allow: bool) -> None:
    truth = tmp_path / "truth.jsonl"
    mock = start_mock("--no-target", "--speed", "10", "--truth", str(truth))  # as recorded
    try:
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        cmd = [sys.executable, "-m", "companion", "replay", str(recorded_flight),
               "--to", f"udp:127.0.0.1:{mock.onboard_port}", *(["--allow-commands"] if allow else [])]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120, check=False)
    finally:
        mock.stop()
    assert done.returncode == 0, done.stderr
    held = [line for line in done.stdout.splitlines() if "held back" in line]
    if allow:
        assert held == [] and _armed_ever(truth)
    else:
        assert len(held) == 1 and "COMMAND_LONG" in held[0] and "SET_ATTITUDE_TARGET" in held[0]
        assert not _armed_ever(truth)
