"""How a ``sitl-mock`` process is started: where it listens by default and whose folder its
relative paths are in."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock.launch import ROOT, free_udp_ports, start_mock

pytestmark = pytest.mark.integration


def test_by_default_the_mock_listens_on_this_machine_only() -> None:
    """No --bind: both links bound to 127.0.0.1 (a mock that answers every interface lets any
    host on the network arm it); the kernel's own address of the sockets is in the ready line."""
    ob, gcs, ob_remote, gcs_remote = free_udp_ports(4)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl_mock", "--onboard-port", str(ob), "--onboard-remote",
         f"127.0.0.1:{ob_remote}", "--gcs-port", str(gcs), "--gcs-remote", f"127.0.0.1:{gcs_remote}",
         "--status-interval", "0", "--no-target", "--duration", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert line.startswith("sitl-mock ready "), err[-2000:]
    ready = json.loads(line[len("sitl-mock ready "):])
    assert ready["onboard_local"] == ["127.0.0.1", ob]
    assert ready["gcs_local"] == ["127.0.0.1", gcs]


def test_bind_still_chooses_another_address() -> None:
    mock = start_mock("--bind", "0.0.0.0", "--no-target")  # the last --bind wins
    try:
        assert mock.ready["onboard_local"][0] == "0.0.0.0"
    finally:
        mock.stop()


def test_relative_paths_given_to_the_mock_are_in_the_callers_folder(tmp_path: Path,
                                                                     monkeypatch) -> None:
    """``companion demo`` from any folder passes ``flights/...truth.jsonl``: the mock must write
    it there, not in the folder the package lives in."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "logs").mkdir()
    mock = start_mock("--no-target", "--duration", "0.2", "--truth", "logs/truth.jsonl")
    mock.proc.wait(timeout=60)
    _, err = mock.stop()
    assert (tmp_path / "logs" / "truth.jsonl").stat().st_size > 0, err[-2000:]
