"""Reading what a PX4 flight left behind, with pymavlink's own reader (not the companion's code).

* :func:`tlog_messages`: every record of a ``.tlog`` (``mavutil``, PX4's ``development``
  dialect), each with its tlog stamp and source ids; a cut last record of a killed process is
  simply the end.
* :func:`autopilot_clock`: the autopilot time (time_boot_ms of its LOCAL_POSITION_NED) at each
  record, so events on the companion's link can be timed in PX4's own (simulated) time.
* :func:`observer_records` / :func:`sidecar_records`: JSON lines, a cut last line tolerated.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

COMPANION_COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER: what the companion sends from
AUTOPILOT = (1, 1)  # PX4 SITL instance 0: system 1, component 1


def only_file(folder: Path, suffix: str) -> Path:
    files = sorted(folder.glob(f"*{suffix}"))
    assert len(files) == 1, f"expected one *{suffix} in {folder}: {files}"
    return files[0]


def tlog_messages(path: Path) -> list[Any]:
    """All messages of a tlog in order (``msg._timestamp`` is the record's UNIX time, s)."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="development")
    out = []
    try:
        while (m := log.recv_match()) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        log.close()
    return out


def is_autopilot(m: Any) -> bool:
    return (m.get_srcSystem(), m.get_srcComponent()) == AUTOPILOT


def is_companion(m: Any) -> bool:
    return m.get_srcComponent() == COMPANION_COMPID


def autopilot_clock(msgs: list[Any]) -> list[int | None]:
    """For each message, the newest autopilot LOCAL_POSITION_NED time_boot_ms so far (ms)."""
    t: int | None = None
    out = []
    for m in msgs:
        if is_autopilot(m) and m.get_type() == "LOCAL_POSITION_NED":
            t = int(m.time_boot_ms)
        out.append(t)
    return out


def px4_mode(custom_mode: int) -> str:
    """PX4's custom_mode as a name (main << 16 | sub << 24), decoded here, not by the companion."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    auto = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
    if main == 4:
        return f"AUTO.{auto.get(sub, sub)}"
    return {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD",
            7: "STABILIZED"}.get(main, f"MODE({main},{sub})")


def json_lines(path: Path) -> list[dict[str, Any]]:
    """Every whole JSON line; only the very last line may be cut (a killed writer)."""
    lines = path.read_text().splitlines() if path.exists() else []
    out = []
    for i, line in enumerate(lines):
        try:
            out.append(json.loads(line))
        except ValueError:
            assert i == len(lines) - 1, f"{path.name}: line {i + 1} of {len(lines)} unreadable"
    return out


def observer_records(path: Path, kind: str | None = None) -> list[dict[str, Any]]:
    recs = json_lines(path)
    return [r for r in recs if kind is None or r["k"] == kind]


def sidecar_records(path: Path) -> list[dict[str, Any]]:
    return json_lines(path)
