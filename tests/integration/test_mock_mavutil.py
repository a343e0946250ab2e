"""pymavlink's ``mavutil`` (what MAVProxy is built on) against a ``sitl-mock`` process.

GCS link: the mock is taken for a PX4 vehicle (mode and arming state as MAVProxy shows them).
Onboard link: the offboard-loss failsafe leaves OFFBOARD within COM_OF_LOSS_T (+ one telemetry
period) of simulated time; the target's reports carry only position and follow (40).
"""

from __future__ import annotations

import math
import os
import time

import pytest

os.environ["MAVLINK20"] = "1"  # before mavutil is imported: MAVLink 2 only
import itertools

from pymavlink import mavutil

from sitl_mock.geo import lla_to_ned
from sitl_mock.launch import start_mock
from sitl_mock.target import reference_ned_m

mavutil.set_dialect("ardupilotmega")  # mavutil's default, re-read with MAVLINK20 set
pytestmark = pytest.mark.integration
HOME = (47.397742, 8.545594, 488.0)


def _connect(port: int):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    return conn


def _recv(conn, kind, timeout_s: float = 10.0, pred=lambda m: True, sysid: int = 1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and m.get_srcSystem() == sysid and pred(m):
            return m
    raise AssertionError(f"no {kind} within {timeout_s} s")


def _command(conn, command: int, *params: float):
    p = list(params) + [math.nan] * (7 - len(params))
    conn.mav.command_long_send(1, 1, command, 0, *p)
    return _recv(conn, "COMMAND_ACK", pred=lambda m: m.command == command)


def test_gcs_link_shows_px4_mode_and_arming_state() -> None:
    mock = start_mock("--no-target")
    try:
        conn = _connect(mock.gcs_remote)
        hb = _recv(conn, "HEARTBEAT")
        assert hb.get_srcComponent() == 1
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
        assert conn.WIRE_PROTOCOL_VERSION == "2.0" or conn.mavlink20()
        assert conn.flightmode == "LOITER"  # mavutil's name for PX4 AUTO.LOITER (HOLD)
        assert not conn.motors_armed()
        ack = _command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        _recv(conn, "HEARTBEAT",
              pred=lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert conn.motors_armed()
        conn.close()
    finally:
        _out, err = mock.stop()
    assert mock.proc.returncode == 0, err[-2000:]


def test_offboard_loss_failsafe_leaves_offboard_within_timeout() -> None:
    mock = start_mock("--no-target")
    try:
        conn = _connect(mock.onboard_remote)
        _recv(conn, "HEARTBEAT")

        def setpoint() -> None:
            conn.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.3)

        for _ in range(10):
            setpoint()
            time.sleep(0.05)
        assert _command(conn, 400, 1).result == 0
        assert _command(conn, 176, 1, 6, 0).result == 0
        for _ in range(10):
            setpoint()
            time.sleep(0.05)
        while conn.recv_match(blocking=False) is not None:  # drain the backlog: fresh times
            pass
        setpoint()
        t_last_ms = _recv(conn, "ATTITUDE").time_boot_ms  # mock time just after the last one
        hb = _recv(conn, "HEARTBEAT", timeout_s=5.0,
                   pred=lambda m: (m.custom_mode >> 16) & 0xFF != 6)
        t_change_ms = _recv(conn, "ATTITUDE").time_boot_ms
        assert (hb.custom_mode >> 16) & 0xFF == 4 and (hb.custom_mode >> 24) == 3  # HOLD
        elapsed_s = (t_change_ms - t_last_ms) / 1000.0
        assert 0.9 <= elapsed_s <= 1.0 + 0.2, elapsed_s  # 1.0 s + telemetry period + slack
        conn.close()
    finally:
        mock.stop()


def test_target_reports_only_position_and_follows_reference_40() -> None:
    mock = start_mock("--target", "--target-rate", "20")
    try:
        conn = _connect(mock.onboard_remote)
        hb = _recv(conn, "HEARTBEAT", sysid=2)
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID
        reports = []
        deadline = time.monotonic() + 10.0
        while len(reports) < 30 and time.monotonic() < deadline:
            m = conn.recv_match(type="FOLLOW_TARGET", blocking=True, timeout=0.5)
            if m is not None:
                reports.append(m)
        conn.close()
    finally:
        mock.stop()
    assert len(reports) >= 30
    for m in reports:
        assert m.get_srcSystem() == 2
        assert m.est_capabilities == 1
        assert list(m.vel) == [0, 0, 0] and list(m.acc) == [0, 0, 0]
        n, e, d = lla_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt, *HOME)
        rn, re_, rd = reference_ned_m(m.timestamp / 1000.0)
        assert abs(n - rn) < 0.02 and abs(e - re_) < 0.02 and abs(d - rd) < 1e-3
    dts = [(b.timestamp - a.timestamp) for a, b in itertools.pairwise(reports)]
    assert all(40 <= dt <= 60 for dt in dts), dts
