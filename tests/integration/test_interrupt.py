"""Ctrl-C as a terminal sends it: SIGINT to the whole process group of ``companion demo`` /
``companion run`` (real processes, real UDP).  An interrupted flight lands, exits 130 (not 0 as
if complete, not 1, no traceback), and the demo's mock outlives the landing (issue 14 item 7)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from sitl_mock.launch import start_mock

ROOT = Path(__file__).resolve().parents[2]


def interrupt_when_tracking(args: list[str], timeout_s: float = 150.0) -> tuple[int, str, str]:
    """Start ``companion *args`` as the leader of its own process group (as a shell starts a
    foreground job), SIGINT the group once it tracks; (rc, stdout, stderr)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-m", "companion", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT),
                            start_new_session=True)
    err: list[str] = []
    tracking = threading.Event()

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            err.append(line)
            if "tracking the target" in line:
                tracking.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        assert tracking.wait(timeout_s), "never tracked:\n" + "".join(err)[-3000:]
        os.killpg(proc.pid, signal.SIGINT)  # the whole group, as Ctrl-C at a terminal
        out, _ = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    return proc.returncode, out, "".join(err)


def test_ctrl_c_on_demo_lands_with_the_mock_alive_and_exits_130(tmp_path: Path) -> None:
    rc, out, err = interrupt_when_tracking(["demo", "--duration", "60", "--speed", "1",
                                            "--log", str(tmp_path), "--json"])
    assert rc == 130, err[-3000:]
    assert "Traceback" not in err
    s = json.loads(out.strip().splitlines()[-1])
    assert s["interrupted"] is True and s["landed"] is True
    assert "interrupted" in s["reason"] and "landed and disarmed" in s["reason"]
    assert s["mock_counters"] is not None  # the mock ran to the end and reported


def test_ctrl_c_on_run_lands_and_exits_130(tmp_path: Path) -> None:
    mock = start_mock("--speed", "1", "--seed", "1", "--target-rate", "20")
    try:
        rc, out, err = interrupt_when_tracking(["run", "--target",
                                                f"udpin:127.0.0.1:{mock.onboard_remote}",
                                                "--duration", "60", "--log", str(tmp_path),
                                                "--json"])
    finally:
        mock.stop()
    assert rc == 130, err[-3000:]
    assert "Traceback" not in err
    s = json.loads(out.strip().splitlines()[-1])
    assert s["interrupted"] is True and s["landed"] is True
    # stderr is a pipe here: the status line comes as plain periodic lines, not redrawn
    plain = [ln for ln in err.splitlines() if ln.startswith("companion: status flying/")]
    assert plain and "\r" not in err


def _processes_with(text: str) -> list[int]:
    """Pids whose command line contains ``text`` (Linux /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            pids.append(int(entry.name))
    return pids


def test_ctrl_c_while_the_demo_starts_its_mock_leaves_no_mock_behind(tmp_path: Path) -> None:
    import time

    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen([sys.executable, "-m", "companion", "demo", "--log", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=str(ROOT), start_new_session=True)
    marker = f"{tmp_path}/demo-"  # the mock's --truth file lies in the log folder
    try:
        deadline = time.monotonic() + 60.0
        while not _processes_with(marker) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _processes_with(marker), "the demo never started its mock"
        os.killpg(proc.pid, signal.SIGINT)  # the mock is starting (or just started)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    deadline = time.monotonic() + 20.0
    while _processes_with(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _processes_with(marker)
    for pid in left:  # do not leave it running whatever the verdict
        os.kill(pid, signal.SIGKILL)
    assert not left, "the mock outlived the interrupted demo"
