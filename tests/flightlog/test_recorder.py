"""Flight recorder: tlog readable by pymavlink, sidecar records, kill -9 and full disk."""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"  # before mavutil is imported: read MAVLink 2 frames
from pymavlink import mavutil

from companion.flightlog.recorder import FlightRecorder, open_recorder, open_recorder_in
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d

REPO = Path(__file__).resolve().parents[2]


class Signals(NamedTuple):
    p_d: np.ndarray
    e_p: np.ndarray
    T: float
    trigger: float
    cause: str


def _frames() -> list[bytes]:
    ap, me = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    return [
        ap.encode(d.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3)),
        me.encode(d.MAVLink_set_attitude_target_message(5, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.5)),
        ap.encode(d.MAVLink_local_position_ned_message(1000, 1, 2, -3, 0, 0, 0)),
    ]


def _read_tlog(path: Path) -> list:
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")  # in case mavutil was imported before MAVLINK20 was set
    log = mavutil.mavlink_connection(str(path))
    msgs = []
    while (msg := log.recv_match()) is not None:
        msgs.append(msg)
    log.close()
    return msgs


def test_tlog_is_read_back_by_pymavlink_with_timestamps(tmp_path: Path) -> None:
    clock = iter([1_700_000_000.25, 1_700_000_000.5, 1_700_000_001.0]).__next__
    with open_recorder(tmp_path / "f.tlog", clock=clock) as rec:
        frames = _frames()
        rec.record_frame(frames[0], "rx")
        rec.record_frame(frames[1], "tx", cause="trigger")
        rec.record_frame(frames[2], "rx")
    msgs = _read_tlog(tmp_path / "f.tlog")
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "SET_ATTITUDE_TARGET", "LOCAL_POSITION_NED"]
    assert [m._timestamp for m in msgs] == pytest.approx([1_700_000_000.25, 1_700_000_000.5, 1_700_000_001.0])
    assert msgs[1].type_mask == 128 and msgs[1].thrust == pytest.approx(0.5)
    raw = (tmp_path / "f.tlog").read_bytes()
    assert raw[:8] == int(1_700_000_000.25e6).to_bytes(8, "big") and raw[8:].startswith(frames[0])


def test_sidecar_tags_sent_frames_and_records_steps(tmp_path: Path) -> None:
    rec = open_recorder_in(tmp_path / "logs", stem="run", clock=lambda: 100.0)
    frames = _frames()
    rec.record_frame(frames[0], "rx")
    rec.record_frame(frames[1], "tx", cause="keepalive")
    rec.record_step(Signals(np.array([1.0, 2.0, 3.0]), np.array([np.nan, 0.0, 0.0]), 9.81, 0.2, "trigger"), 1.5)
    rec.record_event("mode", mode="OFFBOARD")
    rec.close()
    lines = [json.loads(s) for s in (tmp_path / "logs" / "run.jsonl").read_text().splitlines()]
    tx, step, event = lines
    assert tx == {"k": "tx", "t": 100.0, "cause": "keepalive", "msgid": 82, "seq": 0, "tlog_index": 1}
    assert step["signals"] == {"p_d": [1.0, 2.0, 3.0], "e_p": [None, 0.0, 0.0], "T": 9.81,
                               "trigger": 0.2, "cause": "trigger"}
    assert step["t_s"] == 1.5
    assert event["kind"] == "mode" and event["mode"] == "OFFBOARD"
    assert (tmp_path / "logs" / "run.tlog").stat().st_size == 2 * 8 + len(frames[0]) + len(frames[1])


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_full_disk_logs_once_stops_and_never_raises(tmp_path: Path, caplog) -> None:
    caplog.set_level(logging.ERROR, logger="companion.flightlog.recorder")
    rec = open_recorder("/dev/full", tmp_path / "side.jsonl")
    for _ in range(50):
        rec.record_frame(_frames()[1], "tx", cause="trigger")
        rec.record_step({"T": 1.0})
    assert rec.failed and "No space left" in (rec.error or "")
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1
    rec.close()


class _BrokenFile:
    def __init__(self, fail_after: int) -> None:
        self.writes = 0
        self.fail_after = fail_after

    def write(self, data: bytes) -> int:
        self.writes += 1
        if self.writes > self.fail_after:
            raise OSError(5, "Input/output error")
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_write_error_midway_stops_recording_without_raising() -> None:
    tlog, side = _BrokenFile(3), _BrokenFile(100)
    rec = FlightRecorder(tlog, side, clock=lambda: 0.0)  # type: ignore[arg-type]
    for _ in range(10):
        rec.record_frame(_frames()[0], "rx")
    assert rec.failed and rec.frames_written == 3 and tlog.writes == 4


def test_bad_timestamp_is_dropped_not_raised(tmp_path: Path) -> None:
    rec = open_recorder(tmp_path / "a.tlog")
    rec.record_frame(_frames()[0], "rx", t_unix_s=math.nan)
    assert rec.records_dropped == 1 and not rec.failed
    rec.close()


CHILD = textwrap.dedent(
    """
    import sys
    from companion.link.codec import MavlinkCodec, dialect as d
    from companion.flightlog.recorder import open_recorder
    rec = open_recorder(sys.argv[1])
    codec = MavlinkCodec(1, 191)
    i = 0
    while True:
        frame = codec.encode(d.MAVLink_set_attitude_target_message(
            i % 2**32, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.5))
        rec.record_frame(frame, "tx", cause="trigger")
        rec.record_step({"i": i, "T": 9.81})
        print(i, flush=True)
        i += 1
    """
)


def test_kill_9_loses_at_most_the_last_record(tmp_path: Path) -> None:
    tlog = tmp_path / "k.tlog"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tlog)], stdout=subprocess.PIPE, env=env, text=True)
    assert child.stdout is not None
    acknowledged = -1
    try:
        for line in child.stdout:
            acknowledged = int(line)
            if acknowledged >= 300:
                break
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    msgs = _read_tlog(tlog)
    assert len(msgs) >= acknowledged + 1  # every acknowledged record survived
    assert all(m.get_type() == "SET_ATTITUDE_TARGET" for m in msgs)
    lines = tlog.with_suffix(".jsonl").read_text().splitlines()
    parsed = []
    for k, text in enumerate(lines):
        try:
            parsed.append(json.loads(text))
        except json.JSONDecodeError:
            assert k == len(lines) - 1  # only the very last line may be cut
    steps = [p for p in parsed if p["k"] == "step"]
    assert steps[acknowledged]["signals"]["i"] == acknowledged


def test_a_run_that_heard_nothing_leaves_no_files(tmp_path: Path) -> None:
    """A failed connect: only our heartbeats and the config were written; nothing remains."""
    rec = open_recorder_in(tmp_path / "flights" / "new", stem="run")
    rec.record_event("flight_start", config={"a": 1})
    rec.record_frame(_frames()[1], "tx", cause="heartbeat")
    assert rec.discard_if_nothing_heard()
    assert not (tmp_path / "flights").exists()


def test_a_run_that_heard_the_autopilot_keeps_its_log(tmp_path: Path) -> None:
    rec = open_recorder_in(tmp_path, stem="run")
    rec.record_frame(_frames()[0], "rx")
    assert not rec.discard_if_nothing_heard()
    assert (tmp_path / "run.tlog").stat().st_size > 0 and (tmp_path / "run.jsonl").exists()


def test_discard_leaves_files_and_folders_that_were_there_before(tmp_path: Path) -> None:
    old = tmp_path / "old.tlog"
    old.write_bytes(b"x" * 30)
    (tmp_path / "keep.txt").write_text("mine")
    rec = open_recorder(old)
    assert rec.discard_if_nothing_heard()
    assert old.read_bytes() == b"x" * 30 and not (tmp_path / "old.jsonl").exists()
    assert (tmp_path / "keep.txt").exists()


@pytest.mark.parametrize("argv", [["run", "--target", "udpin:127.0.0.1:14540"], ["demo"]])
def test_the_default_log_folder_is_git_ignored(argv: list[str]) -> None:
    """Flights must not show up in ``git status`` (issue 14 item 9)."""
    import shutil

    from companion.cli import build_parser

    log_dir = build_parser().parse_args(argv).log
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git work tree")
    probe = subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q",
                            str(Path(log_dir) / "flight-20260101-000000.tlog")], check=False)
    assert probe.returncode == 0, f"{log_dir}/ is not git-ignored"


def test_step_signals_are_compact_and_their_times_exact(tmp_path: Path) -> None:
    """Step floats with 6 significant digits (figures), times as recorded (issue 14: log size)."""
    rec = open_recorder_in(tmp_path, stem="s", clock=lambda: 1_700_000_000.123456789)
    t_s = 12345.678901234
    rec.record_step({"t_s": t_s, "dt_s": 0.0100000001, "p_ned_m": np.array([0.013260777108371258,
                     -5.422763145357449e-07, -2.0]), "thrust_n": 5.953551738487337, "phase": "track",
                     "p_pred_ned_m": None, "e": float("nan")}, t_s)
    rec.record_event("flight_input", data={"p_ned_m": [0.013260777108371258]})
    rec.close()
    line, event = (tmp_path / "s.jsonl").read_text().splitlines()
    step = json.loads(line)
    assert step["t_s"] == t_s and step["signals"]["t_s"] == t_s and step["signals"]["dt_s"] == 0.0100000001
    assert step["signals"]["p_ned_m"] == [0.0132608, -5.42276e-07, -2.0]
    assert step["signals"]["thrust_n"] == 5.95355 and step["signals"]["e"] is None
    assert '"phase":"track"' in line  # what readers grep for
    assert json.loads(event)["data"]["p_ned_m"] == [0.013260777108371258]  # inputs stay exact
