"""Shared pieces of the fault report (benchmarks/faults_report.py): the row, message filters,
process helpers, and the kill -9 measurement both the client and the companion rows use."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.faults.mavclient import MAIN_OFFBOARD, custom_mode

ROOT = Path(__file__).resolve().parents[1]
FAILSAFE_EVENT = "offboard setpoints lost"


@dataclass(frozen=True, slots=True)
class Row:
    fault: str
    happened: str
    rmse_m: float | None = None
    setpoints_per_s: float | None = None
    failsafes: str = "none"
    counts: str = ""


# ------------------------------------------------------------------ helpers
def _is(kind: str) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == kind and m.get_srcSystem() == 1


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")


def _failsafe_events(stderr: str) -> list[str]:
    """The mock's own mode changes after a loss of setpoints (from its log lines)."""
    out = []
    for line in stderr.splitlines():
        if FAILSAFE_EVENT in line and " mode " in line:
            out.append(line.split(" mode ", 1)[1].split(" (")[0].strip())
    return out


def _truth_states(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [r for r in (json.loads(line) for line in path.read_text().splitlines() if line)
            if r.get("kind") == "state"]


def _rmse(states: list[dict[str, Any]], t0_s: float, t1_s: float,
          ref: Callable[[float], Sequence[float]]) -> float | None:
    errs = [sum((p - r) ** 2 for p, r in zip(s["p_ned_m"], ref(s["t_s"])))
            for s in states if t0_s <= s["t_s"] <= t1_s]
    return math.sqrt(sum(errs) / len(errs)) if errs else None


def _short(counters: dict[str, int], keys: Sequence[str]) -> str:
    return " ".join(f"{k}={counters[k]}" for k in keys if counters.get(k))


def _wait_line(proc: subprocess.Popen, prefix: str, timeout_s: float) -> str | None:
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith(prefix):
            return line
        if not line and proc.poll() is not None:
            return None
    return None


def _kill(proc: subprocess.Popen | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)


def kill_and_time_offboard_exit(gcs: Any, proc: subprocess.Popen) -> tuple[Any, int, int]:
    """SIGKILL ``proc`` (the process streaming setpoints), then wait for the mock to leave
    OFFBOARD; returns (the first non-OFFBOARD heartbeat or None, time_boot_ms at the kill,
    time_boot_ms just after the mode change), both times read from the mock's ATTITUDE."""
    gcs.poll(0.0)
    gcs.wait_for(_is("ATTITUDE"), 1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    att = [m for m in gcs.poll(0.0) + gcs.inbox if _is("ATTITUDE")(m)]
    t_kill = max(m.time_boot_ms for m in att)
    left = gcs.wait_for(lambda m: _is("HEARTBEAT")(m)
                        and m.custom_mode != custom_mode(MAIN_OFFBOARD), 5.0)
    t_left = gcs.wait_for(_is("ATTITUDE"), 1.0).time_boot_ms
    return left, t_kill, t_left
