"""Process faults on the mock side, no companion needed.

* A client process streaming OFFBOARD setpoints is killed with SIGKILL in flight: within
  COM_OF_LOSS_T (+ one setpoint and one telemetry period) of simulated time the mock leaves
  OFFBOARD and runs its failsafe (COM_OBL_RC_ACT: hold, or land and disarm); it does not crash.
* The mock is restarted (a new process on the same ports): a client sees time_boot_ms start over
  and a freshly booted, disarmed vehicle in HOLD.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.launch import ROOT, MockProcess, start_mock

from .mavclient import MAIN_AUTO, MAIN_OFFBOARD, SUB_LAND, SUB_LOITER, Client, custom_mode

pytestmark = [pytest.mark.faults, pytest.mark.integration]

COM_OF_LOSS_T_MS = 1000
SETPOINT_PERIOD_MS = 50  # the streamer's 20 Hz
GCS_ATTITUDE_PERIOD_MS = 50  # the GCS link's ATTITUDE at 20 Hz
SLACK_MS = 30  # control step (4 ms) and the observation of the kill instant


def start_streamer(mock: MockProcess, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
    return subprocess.Popen(
        [sys.executable, "-m", "tests.faults.streamer", "--mock-port", str(mock.onboard_port),
         "--listen-port", str(mock.onboard_remote), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=str(ROOT))


def _wait_line(proc: subprocess.Popen, prefix: str, timeout_s: float) -> str:
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith(prefix):
            return line
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"streamer never said {prefix!r} (rc={proc.poll()})")


def _is(kind: str) -> Any:
    return lambda m: m.get_type() == kind and m.get_srcSystem() == 1


@pytest.mark.parametrize("action, failsafe_mode", [
    (5, custom_mode(MAIN_AUTO, SUB_LOITER)),  # COM_OBL_RC_ACT 5: hold
    (4, custom_mode(MAIN_AUTO, SUB_LAND)),  # 4: land
], ids=["hold", "land"])
def test_sigkill_of_a_streaming_client_triggers_the_offboard_loss_failsafe(
        action: int, failsafe_mode: int) -> None:
    mock = start_mock("--no-target")
    streamer = None
    try:
        with Client(("127.0.0.1", mock.gcs_port), mock.gcs_remote) as gcs:
            streamer = start_streamer(mock, "--loss-action", str(action))
            _wait_line(streamer, "streamer climbed", 30.0)
            gcs.poll(0.0)  # drop what queued up before the climb
            hb = gcs.wait_for(_is("HEARTBEAT"), 3.0)
            assert hb is not None and hb.custom_mode == custom_mode(MAIN_OFFBOARD)
            gcs.poll(0.0)
            streamer.send_signal(signal.SIGKILL)
            streamer.wait(timeout=10)
            last = [m for m in gcs.poll(0.0) + gcs.inbox if _is("ATTITUDE")(m)]
            t_kill_ms = max(m.time_boot_ms for m in last)  # mock time at (just before) the kill
            left = gcs.wait_for(lambda m: _is("HEARTBEAT")(m)
                                and m.custom_mode != custom_mode(MAIN_OFFBOARD), 5.0)
            assert left is not None, "the mock stayed in OFFBOARD"
            t_left_ms = gcs.wait_for(_is("ATTITUDE"), 1.0).time_boot_ms
            assert left.custom_mode == failsafe_mode
            dt_ms = t_left_ms - t_kill_ms
            assert dt_ms <= COM_OF_LOSS_T_MS + GCS_ATTITUDE_PERIOD_MS + SLACK_MS, dt_ms
            # Not before a second of silence (loosely: a starved streamer may pause first).
            assert dt_ms >= COM_OF_LOSS_T_MS - 6 * SETPOINT_PERIOD_MS, dt_ms
            if action == 5:  # hold: stays up, nearly still
                lp = gcs.wait_for(lambda m: _is("LOCAL_POSITION_NED")(m)
                                  and m.time_boot_ms > t_left_ms + 1500, 4.0)
                assert lp is not None and lp.z < -1.0 and abs(lp.vz) < 0.3, lp
                assert gcs.inbox and [m for m in gcs.inbox if _is("HEARTBEAT")(m)][-1] \
                    .base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            else:  # land: touches down and disarms (COM_DISARM_LAND)
                disarmed = gcs.wait_for(lambda m: _is("HEARTBEAT")(m) and not
                                        m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 15.0)
                assert disarmed is not None, "no touchdown and disarm after the land failsafe"
                lp = gcs.wait_for(_is("LOCAL_POSITION_NED"), 1.0)
                assert lp is not None and abs(lp.z) < 0.05
            assert mock.proc.poll() is None, "the mock died"
    finally:
        if streamer is not None and streamer.poll() is None:
            streamer.kill()
            streamer.wait()
        _out, err = mock.stop()
    assert mock.proc.returncode == 0, err[-2000:]
    assert "offboard setpoints lost" in err
    assert "error handling" not in err and "Traceback" not in err


def test_restarted_mock_starts_time_boot_ms_over() -> None:
    first = start_mock("--no-target")
    ports = first.same_ports_args()
    second = None
    try:
        with Client(("127.0.0.1", first.onboard_port), first.onboard_remote) as c:
            before = c.wait_for(lambda m: _is("ATTITUDE")(m) and m.time_boot_ms > 1500, 10.0)
            assert before is not None
            first.proc.send_signal(signal.SIGKILL)  # a crash, then a new process
            first.stop()
            second = start_mock("--no-target", *ports)
            assert second.ready["onboard_local"][1] == first.onboard_port
            after = c.wait_for(_is("ATTITUDE"), 5.0)
            assert after is not None
            assert after.time_boot_ms < before.time_boot_ms and after.time_boot_ms < 1000
            hb = c.wait_for(_is("HEARTBEAT"), 3.0)
            assert hb is not None and hb.custom_mode == custom_mode(MAIN_AUTO, SUB_LOITER)
            assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        first.stop()
        if second is not None:
            second.stop()
