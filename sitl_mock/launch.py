"""Start and stop a real ``sitl-mock`` process on free UDP ports of 127.0.0.1.

For tests and for the companion's end-to-end runs: never assume 14540/14550/14580/18570 are free;
``start_mock()`` picks four free ports, passes them as flags and waits for the mock's
``sitl-mock ready {json}`` line.  The client then listens on ``onboard_remote`` (where the mock
sends from the start) and may send to ``onboard_port``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]  # the project root (holds sitl_mock/)


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct UDP ports that were free a moment ago (bind to 0, read, close)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


@dataclass
class MockProcess:
    proc: subprocess.Popen
    onboard_port: int  # the mock's local onboard port
    gcs_port: int
    onboard_remote: int  # where the mock sends onboard traffic (the client listens here)
    gcs_remote: int
    ready: dict = field(default_factory=dict)
    stderr_file: Any = None  # a temporary file: a pipe could fill up and block the mock

    def same_ports_args(self) -> tuple[str, ...]:
        """The flags that start another mock on exactly these ports (a restart in place)."""
        return ("--onboard-port", str(self.onboard_port),
                "--onboard-remote", f"127.0.0.1:{self.onboard_remote}",
                "--gcs-port", str(self.gcs_port), "--gcs-remote", f"127.0.0.1:{self.gcs_remote}")

    def stop(self, timeout_s: float = 10.0) -> tuple[str, str]:
        """SIGTERM, wait, SIGKILL if needed; return (stdout, stderr)."""
        out = stop_child(self.proc, timeout_s)
        err = ""
        if self.stderr_file is not None:
            self.stderr_file.seek(0)
            err = self.stderr_file.read()
            self.stderr_file.close()
            self.stderr_file = None
        return out, err

    def counters(self, stderr: str) -> dict:
        for line in reversed(stderr.splitlines()):
            if line.startswith("sitl-mock counters "):
                return json.loads(line[len("sitl-mock counters "):])
        raise AssertionError("no counters line in stderr:\n" + stderr[-2000:])


def stop_child(proc: subprocess.Popen, timeout_s: float = 10.0) -> str:
    """SIGTERM a child started with ``stdout=PIPE``, wait, SIGKILL if it hangs; its stdout."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def start_mock(*extra: str, timeout_s: float = 20.0, attempts: int = 3,
               own_session: bool = False) -> MockProcess:
    """Start ``python -m sitl_mock`` on free ports; wait for its ready line.

    The ports were free when picked; if another process takes one before the mock binds it, the
    mock exits with its one-line "already in use" error and this tries again with new ports.
    ``own_session``: the mock runs in a session (and process group) of its own, so a Ctrl-C at
    the terminal (SIGINT to the whole foreground group) does not reach it: ``companion demo``
    needs the vehicle to outlive its own landing, and stops it with :meth:`MockProcess.stop`."""
    for attempt in range(attempts):
        try:
            return _start_once(extra, timeout_s, own_session)
        except _PortRace:
            if attempt == attempts - 1:
                raise AssertionError("sitl-mock: ports kept being taken") from None
    raise AssertionError("unreachable")


class _PortRace(Exception):
    pass


def _start_once(extra: tuple[str, ...], timeout_s: float, own_session: bool = False) -> MockProcess:
    ob, gcs, ob_remote, gcs_remote = free_udp_ports(4)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "sitl_mock", "--bind", "127.0.0.1",
           "--onboard-port", str(ob), "--onboard-remote", f"127.0.0.1:{ob_remote}",
           "--gcs-port", str(gcs), "--gcs-remote", f"127.0.0.1:{gcs_remote}",
           "--status-interval", "0", *extra]
    err_file = tempfile.TemporaryFile(mode="w+", encoding="utf-8")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err_file, text=True,
                            env=env, start_new_session=own_session)  # the caller's folder: its relative paths stay its own
    mp = MockProcess(proc, ob, gcs, ob_remote, gcs_remote, stderr_file=err_file)
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("sitl-mock ready "):
                mp.ready = json.loads(line[len("sitl-mock ready "):])
                return mp
            if not line and proc.poll() is not None:
                break
    except BaseException:  # Ctrl-C while starting: a mock in its own session would outlive us
        mp.stop()
        raise
    _, err = mp.stop()
    if "already in use" in err:
        raise _PortRace(err)
    raise AssertionError(f"sitl-mock did not start: rc={proc.returncode}\n{err[-3000:]}")
