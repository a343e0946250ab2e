"""`companion link-emulator` as a real process between two UDP endpoints speaking MAVLink:
the sik57600 profile's queue and capacity at work, in order, RADIO_STATUS to the companion,
the report at SIGTERM.  Assertions are on counts, never on wall-clock speed."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from companion.linkemu.launch import start_emulator
from sitl_mock.launch import free_udp_ports

pytestmark = pytest.mark.integration
N_BURSTS, BURST = 25, 120  # 120 x 21 B = 2520 B: every burst overflows the 2048 B queue


def _heartbeat(mav: mavlink.MAVLink, n: int) -> bytes:
    mav.seq = n % 256
    return bytes(mavlink.MAVLink_heartbeat_message(2, 12, 0, n, 4, 3).pack(mav))


def _drain(sock: socket.socket, mav: mavlink.MAVLink, until_s: float) -> list[object]:
    msgs: list[object] = []
    while time.monotonic() < until_s:
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        msgs.extend(mav.parse_buffer(data) or [])
    return msgs


def _endpoints(profile: str, seed: int) -> tuple[socket.socket, socket.socket, int, Any]:
    """A companion and an autopilot socket on loopback, and an emulator between them: (companion,
    autopilot, the port the emulator listens on for the autopilot, the emulator)."""
    companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    autopilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for sock in (companion, autopilot):
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.01)
    (ap_bind,) = free_udp_ports(1)
    emu = start_emulator(profile, autopilot.getsockname()[1], ap_bind,
                         companion.getsockname()[1], seed=seed)
    return companion, autopilot, ap_bind, emu


def test_sik57600_queue_and_capacity_shape_a_flood() -> None:
    """The companion sends bursts of 120 heartbeats (21 B each) every ~0.1 s, far more than
    5760 B/s carries: the 2048 B queue takes what fits and tail-drops the rest; what the
    autopilot gets arrives in order, within the air time; RADIO_STATUS reports the queue
    filling; the report adds up."""
    companion, autopilot, ap_bind, emu = _endpoints("sik57600", seed=4)
    try:
        mav_c = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        mav_a = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        # the autopilot speaks first, as PX4 does: its heartbeat reaches the companion's port
        autopilot.sendto(_heartbeat(mav_a, 0), ("127.0.0.1", ap_bind))
        at_autopilot: list[object] = []
        at_companion: list[object] = []
        for k in range(N_BURSTS):  # ~2x the capacity, for ~3 s
            for n in range(k * BURST, (k + 1) * BURST):
                companion.sendto(_heartbeat(mav_c, n), ("127.0.0.1", emu.listen_port))
            at_autopilot += _drain(autopilot, mav_a, time.monotonic() + 0.05)
            at_companion += _drain(companion, mav_c, time.monotonic() + 0.05)
        at_autopilot += _drain(autopilot, mav_a, time.monotonic() + 1.0)
        at_companion += _drain(companion, mav_c, time.monotonic() + 0.2)
    finally:
        rep = emu.stop()
        companion.close()
        autopilot.close()
    assert rep is not None
    up, down = rep["uplink"], rep["downlink"]
    total = N_BURSTS * BURST
    assert up["received"] == total and up["dropped"]["queue"] > 10 * N_BURSTS
    assert 1900 <= up["peak_queue_bytes"] <= 2048
    seq = [m.custom_mode for m in at_autopilot if m.get_type() == "HEARTBEAT"]
    assert seq == sorted(seq) and len(seq) == up["carried"]
    assert up["carried"] + up["dropped_total"] + up["pending"] == total
    assert up["air_s"] == pytest.approx(
        (up["carried"] + up["dropped"]["loss"]) * 21 / 5760.0, rel=0.05)
    assert up["air_s"] + down["air_s"] <= rep["duration_s"]  # one air time budget
    assert rep["air_share"] == pytest.approx((up["air_s"] + down["air_s"]) / rep["duration_s"],
                                             abs=1e-3)
    assert down["carried"] == 1
    statuses = [m for m in at_companion if m.get_type() == "RADIO_STATUS"]
    assert statuses and rep["radio_status_sent"] >= len(statuses)
    assert statuses[0].get_srcSystem() == 51 and statuses[0].get_srcComponent() == 68
    assert min(s.txbuf for s in statuses) < 100  # the flood filled the uplink queue
    assert statuses[-1].fixed == up["dropped"]["queue"] % 65536


def test_a_bad_profile_is_one_line_and_rc_2() -> None:
    proc = subprocess.run([sys.executable, "-m", "companion", "link-emulator", "--profile",
                           "nope", "--autopilot", "127.0.0.1:14580"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no link profile 'nope'" in proc.stderr


def test_duration_ends_it_and_prints_readable_counts() -> None:
    (ap, ap_bind, comp) = free_udp_ports(3)
    proc = subprocess.run([sys.executable, "-m", "companion", "link-emulator", "--profile",
                           "delay100", "--autopilot", f"127.0.0.1:{ap}", "--autopilot-bind",
                           f"127.0.0.1:{ap_bind}", "--companion", f"127.0.0.1:{comp}",
                           "--duration", "0.5"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("link-emulator ready ")
    assert lines[1].startswith("link-emulator delay100 (seed 0, ")
    assert any(line.strip().startswith("uplink   carried 0/0") for line in lines)


def test_an_unresolvable_autopilot_host_is_one_line_and_rc_2() -> None:
    proc = subprocess.run([sys.executable, "-m", "companion", "link-emulator", "--profile",
                           "wifi", "--autopilot", "nosuchhost.invalid:14580", "--autopilot-bind",
                           "127.0.0.1:0", "--duration", "0.1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "cannot resolve host 'nosuchhost.invalid'" in proc.stderr


def test_sik57600_tdm_carries_in_order_on_its_schedule_and_reports_the_round() -> None:
    """The TDM profile as a real process: 20 heartbeats a second for 2 s reach the autopilot in
    order, each within a round and a packet of the emulator's schedule (its own times, not the
    host's), and the report names the round."""
    companion, autopilot, ap_bind, emu = _endpoints("sik57600_tdm", seed=2)
    try:
        mav_c = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        mav_a = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        autopilot.sendto(_heartbeat(mav_a, 0), ("127.0.0.1", ap_bind))
        at_autopilot: list[object] = []
        for n in range(40):
            companion.sendto(_heartbeat(mav_c, n), ("127.0.0.1", emu.listen_port))
            at_autopilot += _drain(autopilot, mav_a, time.monotonic() + 0.05)
        at_autopilot += _drain(autopilot, mav_a, time.monotonic() + 1.0)
    finally:
        rep = emu.stop()
        companion.close()
        autopilot.close()
    assert rep is not None and rep["air"] == "tdm"
    assert rep["tdm"]["round_ms"] == pytest.approx(235.1) and 0 <= rep["tdm"]["phase_ms"] < 235.1
    up = rep["uplink"]
    seq = [m.custom_mode for m in at_autopilot if m.get_type() == "HEARTBEAT"]
    assert seq == sorted(seq) and len(seq) == up["carried"] >= 35  # 1 % loss
    assert up["max_delay_ms"] < 235.1 + 30.0
