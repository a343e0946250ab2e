"""The live status line of a real ``companion run`` against the real mock (issue 14 item 6):
rewritten in place when stderr is a terminal (a pseudo-terminal here), while stdout stays one
JSON object."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
from pathlib import Path

from companion.status import CLEAR
from sitl_mock.launch import start_mock

ROOT = Path(__file__).resolve().parents[2]


def test_on_a_terminal_the_status_line_is_redrawn_in_place(tmp_path: Path) -> None:
    mock = start_mock("--speed", "1", "--seed", "1", "--target-rate", "20")
    master, slave = pty.openpty()
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    try:
        proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--target",
                                 f"udpin:127.0.0.1:{mock.onboard_remote}", "--duration", "2",
                                 "--log", str(tmp_path), "--json"],
                                stdout=subprocess.PIPE, stderr=slave, text=True, env=env,
                                cwd=str(ROOT))
        os.close(slave)
        chunks: list[bytes] = []
        while True:  # drain the terminal until the companion closes it
            ready, _, _ = select.select([master], [], [], 120.0)
            if not ready:
                break
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the slave side is closed
                break
            if not data:
                break
            chunks.append(data)
        out, _ = proc.communicate(timeout=120)
    finally:
        os.close(master)
        mock.stop()
    term = b"".join(chunks).decode("utf-8", "replace")
    # the flight's outcome is not the point here (tests/integration/test_companion_run.py)
    assert proc.returncode in (0, 1) and "Traceback" not in term, term[-3000:]
    assert "landed" in json.loads(out.strip().splitlines()[-1])  # stdout: the JSON only
    drawn = [seg for seg in term.split(CLEAR) if seg.startswith("companion: flying/")]
    assert len(drawn) >= 5, term[-3000:]  # redrawn in place while it flew
    assert "mode OFFBOARD" in drawn[-1] and "error " in drawn[-1] and "setpoints/s" in drawn[-1]
    assert "companion: status" not in term  # no plain lines on a terminal
