"""Start and stop a real ``companion link-emulator`` process (for ``companion demo --link``).

A child process, not a task in the companion's own process: the emulator's timers then never
compete with the control loop for the interpreter.  It is started with ``--json`` and ports
chosen here; ``start_emulator`` waits for its ``link-emulator ready {json}`` line, ``stop()``
sends SIGTERM and returns the JSON report it prints on the way out.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
READY = "link-emulator ready "


class EmulatorStartError(RuntimeError):
    """The emulator did not come up; ``str(exc)`` is one line."""


@dataclass
class EmulatorProcess:
    proc: subprocess.Popen[str]
    ready: dict[str, Any] = field(default_factory=dict)
    stderr_file: Any = None

    @property
    def listen_port(self) -> int:
        return int(self.ready["listen"][1])

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any] | None:
        """SIGTERM, wait (SIGKILL if it hangs); the emulator's report, or None if it gave none."""
        from sitl_mock.launch import stop_child

        out = stop_child(self.proc, timeout_s)
        if self.stderr_file is not None:
            self.stderr_file.close()
            self.stderr_file = None
        return report_from_output(out)


def report_from_output(out: str) -> dict[str, Any] | None:
    """The JSON report ``companion link-emulator --json`` prints last on its way out, or None."""
    for line in reversed(out.splitlines()):
        if line.startswith("{"):
            try:
                rep: dict[str, Any] = json.loads(line)
                return rep
            except ValueError:
                return None
    return None


def start_emulator(profile: str, autopilot_port: int, autopilot_bind_port: int,
                   companion_port: int, seed: int = 0,
                   timeout_s: float = 20.0) -> EmulatorProcess:
    """``companion link-emulator`` on 127.0.0.1 with these ports (its listen port: a free one)."""
    cmd = [sys.executable, "-m", "companion", "link-emulator", "--profile", profile,
           "--autopilot", f"127.0.0.1:{autopilot_port}",
           "--autopilot-bind", f"127.0.0.1:{autopilot_bind_port}",
           "--companion", f"127.0.0.1:{companion_port}", "--listen", "127.0.0.1:0",
           "--seed", str(seed), "--json"]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    err = tempfile.TemporaryFile(mode="w+", encoding="utf-8")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True, env=env,
                            cwd=str(ROOT))
    emu = EmulatorProcess(proc, stderr_file=err)
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith(READY):
            emu.ready = json.loads(line[len(READY):])
            return emu
        if not line and proc.poll() is not None:
            break
    if proc.poll() is None:
        proc.kill()
    proc.communicate()
    err.seek(0)
    lines = err.read().strip().splitlines()
    err.close()
    raise EmulatorStartError("link-emulator did not start: "
                             + (lines[-1] if lines else f"rc {proc.returncode}"))
