"""Process and link faults of a real ``companion run`` flying a real ``sitl-mock`` on 127.0.0.1.

* kill -9 of the companion while tracking: the mock leaves OFFBOARD within COM_OF_LOSS_T (+ one
  telemetry period) of its own time and holds (COM_OBL_RC_ACT 5, the mock's default); the
  companion's tlog reads with pymavlink to its last record and every sidecar line but possibly
  the last parses;
* the mock restarted while tracking (kill -9, a new process on the same ports; time_boot_ms
  starts over): the companion notices, sends no setpoint to the new autopilot, never arms it or
  puts it in OFFBOARD, and ends with exit status 1 and the reason in its JSON;
* 10 % loss both ways through the loopback fault relay (tests/faults/relay.py): the companion
  flies, lands and exits 0.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.launch import ROOT, free_udp_ports, start_mock

from .mavclient import MAIN_OFFBOARD, Client, custom_mode
from .relay import PROFILES, FaultProfile, RelayThread

pytestmark = [pytest.mark.faults, pytest.mark.integration]

COM_OF_LOSS_T_MS = 1000  # configs/mock.toml
GCS_ATTITUDE_PERIOD_MS = 50  # the GCS link's ATTITUDE at 20 Hz
SLACK_MS = 30  # control step and the observation of the kill instant
SETPOINT_MSGID = 82


class Companion:
    """``companion run`` as a child process, its stderr read by a thread (progress lines)."""

    def __init__(self, target_url: str, log_dir: Path, *extra: str) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "companion", "run", "--target", target_url,
             "--log", str(log_dir), "--json", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))
        self.lines: list[str] = []
        self.tracking = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            if "tracking the target" in line:
                self.tracking.set()

    def wait_tracking(self, timeout_s: float = 60.0) -> None:
        assert self.tracking.wait(timeout_s), "companion never tracked:\n" + self.text()[-3000:]

    def text(self) -> str:
        return "".join(self.lines)

    def summary(self, timeout_s: float = 90.0) -> dict[str, Any]:
        assert self.proc.stdout is not None  # stderr belongs to the reader thread
        timer = threading.Timer(timeout_s, self.proc.kill)
        timer.start()
        try:
            out = self.proc.stdout.read()
            self.proc.wait()
        finally:
            timer.cancel()
        self._thread.join(timeout=5)
        assert out.strip(), "no JSON summary:\n" + self.text()[-3000:]
        return json.loads(out.strip().splitlines()[-1])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _is(kind: str) -> Any:
    return lambda m: m.get_type() == kind and m.get_srcSystem() == 1


def _only_file(log_dir: Path, suffix: str) -> Path:
    files = sorted(log_dir.glob(f"*{suffix}"))
    assert len(files) == 1, files
    return files[0]


def _tlog_messages(path: Path) -> list[Any]:
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    try:
        while (m := log.recv_match()) is not None:
            out.append(m)
    finally:
        log.close()
    return out


def _truth(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a cut last line of a killed process
        if rec.get("kind") == "state":
            out.append(rec)
    return out


def test_kill9_of_the_companion_in_flight_failsafes_the_mock_and_keeps_the_records(
        tmp_path: Path) -> None:
    mock = start_mock("--speed", "2", "--seed", "5", "--target-rate", "20")
    comp = None
    try:
        with Client(("127.0.0.1", mock.gcs_port), mock.gcs_remote) as gcs:
            comp = Companion(f"udpin:127.0.0.1:{mock.onboard_remote}", tmp_path,
                             "--duration", "300")
            comp.wait_tracking()
            hb = gcs.wait_for(lambda m: _is("HEARTBEAT")(m)
                              and m.custom_mode == custom_mode(MAIN_OFFBOARD), 5.0)
            assert hb is not None, "mock not in OFFBOARD while the companion tracks"
            gcs.wait_for(lambda m: False, 1.5)  # a few seconds (mock time) of tracking
            gcs.poll(0.0)
            gcs.wait_for(_is("ATTITUDE"), 1.0)
            comp.proc.send_signal(signal.SIGKILL)
            comp.proc.wait(timeout=10)
            last = [m for m in gcs.poll(0.0) + gcs.inbox if _is("ATTITUDE")(m)]
            t_kill_ms = max(m.time_boot_ms for m in last)
            left = gcs.wait_for(lambda m: _is("HEARTBEAT")(m)
                                and m.custom_mode != custom_mode(MAIN_OFFBOARD), 5.0)
            assert left is not None, "the mock stayed in OFFBOARD"
            t_left_ms = gcs.wait_for(_is("ATTITUDE"), 1.0).time_boot_ms
            assert t_left_ms - t_kill_ms <= COM_OF_LOSS_T_MS + GCS_ATTITUDE_PERIOD_MS + SLACK_MS
            # held: still in the air, nearly still, armed (COM_OBL_RC_ACT 5)
            lp = gcs.wait_for(lambda m: _is("LOCAL_POSITION_NED")(m)
                              and m.time_boot_ms > t_left_ms + 1500, 4.0)
            assert lp is not None and lp.z < -1.0 and abs(lp.vz) < 0.3, lp
            hbs = [m for m in gcs.inbox if _is("HEARTBEAT")(m)]
            assert hbs and hbs[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert mock.proc.poll() is None, "the mock died"
    finally:
        if comp is not None:
            comp.kill()
        _out, err = mock.stop()
    assert "offboard setpoints lost" in err and "Traceback" not in err
    assert comp.proc.returncode == -signal.SIGKILL

    # the records up to the kill
    msgs = _tlog_messages(_only_file(tmp_path, ".tlog"))
    setpoints = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"
                 and m.get_srcComponent() == 191]
    assert len(setpoints) > 50 and any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs)
    lines = _only_file(tmp_path, ".jsonl").read_text().splitlines()
    parsed = []
    for i, line in enumerate(lines):
        try:
            parsed.append(json.loads(line))
        except ValueError:
            assert i == len(lines) - 1, f"sidecar line {i + 1} of {len(lines)} unreadable"
    steps = [r for r in parsed if r.get("k") == "step" or r.get("kind") == "flight_setpoint"]
    assert steps, "no control records in the sidecar"
    assert any('"phase":"track"' in line for line in lines)


def test_mock_restart_in_flight_is_noticed_and_never_rearmed(tmp_path: Path) -> None:
    first = start_mock("--speed", "2", "--seed", "6", "--target-rate", "20")
    ports = first.same_ports_args()
    truth2 = tmp_path / "truth2.jsonl"
    second = None
    comp = None
    try:
        comp = Companion(f"udpin:127.0.0.1:{first.onboard_remote}", tmp_path, "--duration", "300")
        comp.wait_tracking()
        time.sleep(1.0)
        first.proc.send_signal(signal.SIGKILL)  # a crash ...
        first.stop()
        t_kill = time.time()
        second = start_mock("--speed", "2", "--seed", "6", "--truth", str(truth2), *ports)
        t_ready = time.time()  # ... and a new autopilot on the same ports
        s = comp.summary(timeout_s=60)
        time.sleep(1.0)  # the new mock keeps running a while: nothing arms it
    finally:
        if comp is not None:
            comp.kill()
        first.stop()
        if second is not None:
            second.stop()
    assert comp.proc.returncode == 1, comp.text()[-2000:]
    assert "Traceback" not in comp.text()
    assert s["landed"] is False
    if t_ready - t_kill < 2.5:  # back before the companion's 3 s heartbeat timeout
        assert s["autopilot_rebooted"] is True, s["reason"]
        assert "restarted" in s["reason"] or "rebooted" in s["reason"], s["reason"]
        assert "time_boot_ms started over" in comp.text()
    else:  # a slow machine: the companion gave up on the lost autopilot first
        assert "lost" in s["reason"] or s["autopilot_rebooted"], s["reason"]
    states = _truth(truth2)
    assert states, "the second mock wrote no ground truth"
    assert not any(x["armed"] for x in states), "the new autopilot was armed"
    assert "OFFBOARD" not in {x["mode"] for x in states}
    # nothing sent to the new autopilot but (at most) heartbeats: no setpoint, no command
    tlog = _only_file(tmp_path, ".tlog").read_bytes()
    late_tx = []
    i = 0
    while i + 8 + 12 <= len(tlog):
        stamp_s = int.from_bytes(tlog[i:i + 8], "big") / 1e6
        j = i + 8
        n = 10 + tlog[j + 1] + 2 + (13 if tlog[j + 2] & 1 else 0)
        frame = tlog[j:j + n]
        msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        if frame[6] == 191 and stamp_s >= t_ready - 0.05:
            late_tx.append(msgid)
        i = j + n
    assert not set(late_tx) - {0}, late_tx  # HEARTBEAT (0) only


def fly_through_relay(tmp_path: Path, duration_s: float, mock_args: tuple[str, ...],
                      seed: int, **faults: FaultProfile) -> tuple[Any, dict, str, dict]:
    """The companion flies the mock through a fault relay: (companion, summary, mock stderr,
    relay stats)."""
    listen = free_udp_ports(1)[0]
    with RelayThread(("127.0.0.1", listen), None, seed=seed, **faults) as relay:
        mock = start_mock(*mock_args, "--seed", "7", "--target-rate", "20",
                          "--onboard-remote", f"127.0.0.1:{relay.b_port}")
        comp = None
        try:
            comp = Companion(f"udpin:127.0.0.1:{listen}", tmp_path, "--duration", f"{duration_s:g}")
            s = comp.summary(timeout_s=120)
        finally:
            if comp is not None:
                comp.kill()
            _out, err = mock.stop()
        stats = relay.stats()
    return comp, s, err, stats


def test_companion_flies_and_lands_through_ten_percent_loss(tmp_path: Path) -> None:
    comp, s, err, stats = fly_through_relay(tmp_path, 4.0, ("--speed", "2"), 3,
                                            a_to_b=PROFILES["loss10"], b_to_a=PROFILES["loss10"])
    assert comp.proc.returncode == 0, comp.text()[-3000:]
    assert "Traceback" not in comp.text()
    assert s["landed"] is True and s["reason"] == "landed and disarmed"
    assert s["offboard_failsafes"] == 0 and s["tracking_s"] >= 4.0 - 0.02
    assert stats["a_to_b"]["lost"] > 0 and stats["b_to_a"]["lost"] > 0, stats
    assert "offboard setpoints lost" not in err


def test_a_lost_landing_command_is_no_offboard_failsafe(tmp_path: Path) -> None:
    """The first three DO_SET_MODE AUTO.LAND datagrams are dropped (the session re-sends every
    0.5 s): PX4 (the mock) stays in OFFBOARD 1.5 s longer than COM_OF_LOSS_T (1 s) allows
    without setpoints, so the companion must fly on until the landing is taken (seen in CI
    over 10 % loss: "autopilot left OFFBOARD for AUTO.LOITER while our AUTO.LAND was pending")."""
    comp, s, err, stats = fly_through_relay(tmp_path, 2.0, (), 1,
                                            a_to_b=FaultProfile(drop_land_commands=3))
    assert stats["a_to_b"]["land_commands_dropped"] == 3, stats
    assert comp.proc.returncode == 0, comp.text()[-3000:]
    assert s["landed"] is True and s["reason"] == "landed and disarmed"
    assert s["offboard_failsafes"] == 0, comp.text()[-2000:]
    assert "offboard setpoints lost" not in err
    assert "while our AUTO.LAND was pending" not in comp.text()
