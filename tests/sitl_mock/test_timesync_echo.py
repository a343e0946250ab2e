"""The mock answers TIMESYNC as PX4 does and streams ATTITUDE_TARGET as PX4's onboard link does."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot

from .helpers import Client, quiet_config


def make() -> tuple[Autopilot, Client]:
    ap = Autopilot(quiet_config())
    return ap, Client(ap)


def test_timesync_request_is_answered_with_boot_time_in_ns_at_us_resolution() -> None:
    ap, cl = make()
    cl.run(1.2)
    (reply,) = [m for m in cl.send(mavlink.MAVLink_timesync_message(0, 987_654_321))
                if m.get_type() == "TIMESYNC"]
    assert reply.ts1 == 987_654_321  # echoed
    assert reply.tc1 == int(ap.t_s * 1e6) * 1000 and reply.tc1 % 1000 == 0


def test_timesync_answer_is_not_answered_again() -> None:
    _ap, cl = make()
    assert not [m for m in cl.send(mavlink.MAVLink_timesync_message(5, 6))
                if m.get_type() == "TIMESYNC"]


def test_attitude_target_echoes_each_new_rate_setpoint_once_at_most_10_hz() -> None:
    ap, cl = make()
    cl.run(0.3, thrust=0.5)
    assert cl.ack(400, 1) == 0 and cl.ack(176, 1, 6, 0) == 0
    cl.inbox.clear()
    cl.rates(0.55, 0.1, -0.2, 0.3)
    cl.run(0.5)  # no further setpoint: one echo, then silence (PX4 sends on update only)
    echoes = [m for m in cl.inbox if m.get_type() == "ATTITUDE_TARGET"]
    assert len(echoes) == 1
    e = echoes[0]
    f32 = struct.unpack("<3f", struct.pack("<3f", 0.1, -0.2, 0.3))  # as the wire carries them
    assert (e.body_roll_rate, e.body_pitch_rate, e.body_yaw_rate) == f32
    cl.inbox.clear()
    cl.run(1.0, thrust=0.6, step_s=0.02)  # a setpoint every 20 ms: echoes at the 10 Hz slots
    n = sum(1 for m in cl.inbox if m.get_type() == "ATTITUDE_TARGET")
    assert 9 <= n <= 11


def test_no_attitude_target_while_disarmed() -> None:
    _ap, cl = make()
    cl.run(1.0, thrust=0.0)
    assert not [m for m in cl.inbox if m.get_type() == "ATTITUDE_TARGET"]
