"""The sans-I/O autopilot: identity, commands, offboard, failsafe, auto-disarm (no sockets)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import GCS, Autopilot
from sitl_mock.config import default_config
from sitl_mock.modes import Mode

from .helpers import NAN, Client, quiet_config

ARM, SET_MODE, TAKEOFF, LAND, RTL = 400, 176, 22, 21, 20
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3
HOLD_CUSTOM = (4 << 16) | (3 << 24)
OFFBOARD_CUSTOM = 6 << 16


def make(cfg=None) -> tuple[Autopilot, Client]:
    ap = Autopilot(cfg or quiet_config())
    return ap, Client(ap)


def offboard_climb(cl: Client) -> None:
    cl.run(0.3, thrust=0.5)
    assert cl.ack(ARM, 1) == ACCEPTED
    assert cl.ack(SET_MODE, 1, 6, 0) == ACCEPTED
    cl.run(2.0, thrust=0.65)


def test_boots_disarmed_landed_in_hold() -> None:
    ap, cl = make()
    cl.run(1.01)
    hb = cl.last("HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.custom_mode == HOLD_CUSTOM
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert cl.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert ap.vehicle.plant.p_ned_m == (0.0, 0.0, 0.0)


def test_heartbeat_is_1hz_and_time_boot_ms_is_simulated() -> None:
    _ap, cl = make()
    cl.run(2.5)
    hbs = [m for m in cl.inbox if m.get_type() == "HEARTBEAT"]
    assert len(hbs) == 3  # t = 0, 1, 2
    assert cl.last("ATTITUDE").time_boot_ms == pytest.approx(2500, abs=15)


@pytest.mark.parametrize(
    ("name", "hz"),
    [("ATTITUDE", 100), ("ATTITUDE_QUATERNION", 50), ("LOCAL_POSITION_NED", 30),
     ("GLOBAL_POSITION_INT", 50), ("HIGHRES_IMU", 50), ("SYS_STATUS", 1)],
)
def test_onboard_default_rates(name: str, hz: float) -> None:
    _ap, cl = make()
    cl.run(2.0)
    n = sum(1 for m in cl.inbox if m.get_type() == name)
    assert abs(n - 2 * hz) <= 1


def test_sys_status_reports_gps_and_prearm_healthy() -> None:
    _ap, cl = make()
    cl.run(1.0)
    s = cl.last("SYS_STATUS")
    for bit in (mavlink.MAV_SYS_STATUS_SENSOR_GPS, mavlink.MAV_SYS_STATUS_PREARM_CHECK,
                mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO, mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG):
        assert s.onboard_control_sensors_present & bit
        assert s.onboard_control_sensors_enabled & bit
        assert s.onboard_control_sensors_health & bit


def test_arm_is_acked_once_per_retry_and_idempotent() -> None:
    ap, cl = make()
    results = [cl.ack(ARM, 1) for _ in range(4)]  # MAVSDK retries 4 times
    assert results == [ACCEPTED] * 4 and ap.armed
    hb = [m for m in cl.inbox if m.get_type() == "HEARTBEAT"][-1]
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # announced at once


def test_nan_in_a_used_parameter_is_denied_and_unused_nan_is_fine() -> None:
    _ap, cl = make()
    assert cl.ack(ARM, NAN) == DENIED
    assert cl.ack(ARM, 1, NAN, NAN, NAN, NAN, NAN, NAN) == ACCEPTED


def test_unknown_command_is_unsupported_never_silent() -> None:
    _ap, cl = make()
    assert cl.ack(31337) == UNSUPPORTED


def test_command_for_another_system_is_ignored_and_counted() -> None:
    ap, cl = make()
    assert cl.command(ARM, 1, target=7) == []
    assert not ap.armed and ap.counters()["other_target"] == 1


def test_command_int_is_answered_like_command_long() -> None:
    ap, cl = make()
    replies = cl.send(mavlink.MAVLink_command_int_message(
        1, 1, 0, ARM, 0, 0, 1, 0, NAN, NAN, 0, 0, NAN))
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].result == ACCEPTED and ap.armed


def test_offboard_rejected_without_setpoint_stream() -> None:
    ap, cl = make()
    assert cl.ack(SET_MODE, 1, 6, 0) == TEMP_REJECTED
    assert ap.mode == Mode.HOLD


def test_offboard_shifted_main_mode_is_denied() -> None:
    _ap, cl = make()
    cl.run(0.2, thrust=0.5)
    assert cl.ack(SET_MODE, 1, 6 << 16, 0) == DENIED


def test_throttle_ignore_setpoints_do_not_make_the_stream_alive() -> None:
    _ap, cl = make()
    for _ in range(5):
        cl.rates(0.5, mask=128 | 64)
        cl.run(0.05)
    assert cl.ack(SET_MODE, 1, 6, 0) == TEMP_REJECTED


def test_offboard_accepted_and_announced_in_next_heartbeat() -> None:
    _ap, cl = make()
    cl.run(0.2, thrust=0.5)
    replies = cl.command(SET_MODE, 129, 6, NAN)
    kinds = [m.get_type() for m in replies]
    assert "COMMAND_ACK" in kinds and "HEARTBEAT" in kinds
    hb = next(m for m in replies if m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == OFFBOARD_CUSTOM


def test_offboard_body_rates_and_thrust_climb() -> None:
    ap, cl = make()
    offboard_climb(cl)
    assert ap.mode == Mode.OFFBOARD
    assert ap.vehicle.plant.p_ned_m[2] < -1.0  # NED z negative = up
    assert cl.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_IN_AIR


@pytest.mark.parametrize(("act", "mode"), [(5, Mode.HOLD), (4, Mode.LAND), (3, Mode.RTL),
                                           (0, Mode.POSCTL)])
def test_offboard_loss_failsafe_within_com_of_loss_t(act: int, mode: Mode) -> None:
    ap, cl = make()
    ap.params["COM_OBL_RC_ACT"] = act
    offboard_climb(cl)
    t_last = ap.offboard.last_t_s
    while ap.mode == Mode.OFFBOARD and ap.t_s < t_last + 3.0:
        ap.advance(ap.t_s + 0.001)
    assert ap.mode == mode
    assert 1.0 <= ap.t_s - t_last <= 1.0 + 0.01  # + one control period
    assert ap.armed  # a failsafe flies; it does not drop the vehicle


def test_setpoints_outside_offboard_refresh_liveness_but_are_not_applied() -> None:
    ap, cl = make()
    assert cl.ack(ARM, 1) == ACCEPTED
    cl.run(1.0, thrust=1.0)
    assert ap.mode == Mode.HOLD and ap.vehicle.on_ground


def test_disarm_in_air_refused_unless_forced() -> None:
    ap, cl = make()
    offboard_climb(cl)
    assert cl.ack(ARM, 0) == TEMP_REJECTED and ap.armed
    assert cl.ack(ARM, 0, 21196) == ACCEPTED and not ap.armed


def test_land_then_auto_disarm_after_com_disarm_land() -> None:
    ap, cl = make()
    offboard_climb(cl)
    assert cl.ack(LAND) == ACCEPTED and ap.mode == Mode.LAND
    assert cl.ack(LAND) == ACCEPTED  # retry: idempotent
    t0 = ap.t_s
    while not ap.vehicle.on_ground and ap.t_s < t0 + 20:
        ap.advance(ap.t_s + 0.01)
    assert ap.vehicle.on_ground and ap.armed
    t_touch = ap.t_s
    while ap.armed and ap.t_s < t_touch + 5:
        ap.advance(ap.t_s + 0.01)
    assert not ap.armed and ap.t_s - t_touch == pytest.approx(2.0, abs=0.05)


def test_disarms_when_armed_on_ground_without_takeoff() -> None:
    ap, cl = make()
    assert cl.ack(ARM, 1) == ACCEPTED
    cl.run(9.9)
    assert ap.armed
    cl.run(0.2)
    assert not ap.armed


def test_takeoff_climbs_to_mis_takeoff_alt_then_holds() -> None:
    ap, cl = make()
    assert cl.ack(ARM, 1) == ACCEPTED
    assert cl.ack(TAKEOFF) == ACCEPTED
    cl.run(8.0)
    assert ap.mode == Mode.HOLD
    assert ap.vehicle.plant.p_ned_m[2] == pytest.approx(-2.5, abs=0.2)


def test_rtl_returns_home_and_lands() -> None:
    ap, cl = make()
    cl.run(0.2)
    cl.position(3.0, -2.0, -3.0)
    assert cl.ack(ARM, 1) == ACCEPTED
    assert cl.ack(SET_MODE, 1, 6, 0) == ACCEPTED
    for _ in range(200):  # 10 s of position setpoints at 20 Hz
        cl.position(3.0, -2.0, -3.0)
        cl.run(0.05)
    p = ap.vehicle.plant.p_ned_m
    assert math.dist(p, (3.0, -2.0, -3.0)) < 0.3  # SET_POSITION_TARGET_LOCAL_NED flown
    assert cl.ack(RTL) == ACCEPTED
    cl.run(30.0)
    p = ap.vehicle.plant.p_ned_m
    assert math.hypot(p[0], p[1]) < 0.5 and ap.vehicle.on_ground and not ap.armed


def test_set_message_interval_changes_one_stream() -> None:
    _ap, cl = make()
    assert cl.ack(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000) == ACCEPTED  # 10 Hz
    assert cl.ack(511, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, -1) == ACCEPTED  # off
    cl.inbox.clear()
    cl.run(1.0)
    count = {k: sum(1 for m in cl.inbox if m.get_type() == k)
             for k in ("ATTITUDE", "HIGHRES_IMU", "ATTITUDE_QUATERNION")}
    assert abs(count["ATTITUDE"] - 10) <= 1 and count["HIGHRES_IMU"] == 0
    assert abs(count["ATTITUDE_QUATERNION"] - 50) <= 1
    assert cl.ack(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0) == ACCEPTED  # back to default
    cl.inbox.clear()
    cl.run(1.0)
    assert abs(sum(1 for m in cl.inbox if m.get_type() == "ATTITUDE") - 100) <= 1


@pytest.mark.parametrize("msg_id", [mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN])
def test_request_message_is_acked_then_sent(msg_id: int) -> None:
    _ap, cl = make()
    replies = cl.command(512, msg_id)
    assert replies[0].get_type() == "COMMAND_ACK" and replies[0].result == ACCEPTED
    assert replies[1].get_msgId() == msg_id


def test_home_position_is_the_configured_home() -> None:
    _ap, cl = make()
    home = next(m for m in cl.command(512, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            if m.get_type() == "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)


def test_ping_is_answered_to_its_sender() -> None:
    _ap, cl = make()
    (reply,) = cl.send(mavlink.MAVLink_ping_message(123, 9, 0, 0))
    assert reply.get_type() == "PING" and reply.seq == 9 and reply.time_usec == 123
    assert (reply.target_system, reply.target_component) == (255, 190)


def test_set_mode_message_changes_mode_and_is_acked() -> None:
    ap, cl = make()
    assert cl.ack(ARM, 1) == ACCEPTED
    replies = cl.send(mavlink.MAVLink_set_mode_message(1, 1, (4 << 16) | (2 << 24)))
    assert [m.result for m in replies if m.get_type() == "COMMAND_ACK"] == [ACCEPTED]
    assert ap.mode == Mode.TAKEOFF


def test_gcs_link_gets_its_own_replies_and_rates() -> None:
    ap = Autopilot(default_config())
    gcs = Client(ap, link=GCS)
    assert gcs.ack(ARM, 1) == ACCEPTED
    gcs.run(1.0)
    assert abs(sum(1 for m in gcs.inbox if m.get_type() == "ATTITUDE") - 20) <= 1


def test_params_list_read_and_set() -> None:
    ap, cl = make()
    values = [m for m in cl.send(mavlink.MAVLink_param_request_list_message(1, 1))
              if m.get_type() == "PARAM_VALUE"]
    names = {m.param_id for m in values}
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_DISARM_LAND"} <= names
    (v,) = cl.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 0.5,
                                                     mavlink.MAV_PARAM_TYPE_REAL32))
    assert v.param_id == "COM_OF_LOSS_T" and v.param_value == pytest.approx(0.5)
    assert ap.params["COM_OF_LOSS_T"] == 0.5
    (v,) = cl.send(mavlink.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1))
    assert v.param_type == mavlink.MAV_PARAM_TYPE_INT32
    import struct
    assert struct.unpack("<i", struct.pack("<f", v.param_value))[0] == 5  # bytewise, as PX4


def test_param_set_out_of_range_is_not_applied() -> None:
    ap, cl = make()
    cl.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", NAN,
                                              mavlink.MAV_PARAM_TYPE_REAL32))
    assert ap.params["COM_OF_LOSS_T"] == 1.0 and ap.counters()["invalid"] == 1


def test_nan_setpoint_is_rejected_and_counted() -> None:
    ap, cl = make()
    cl.rates(NAN)
    assert ap.offboard.kind == "" and ap.counters()["invalid"] == 1


def test_disturbance_run_is_reproducible_with_the_seed() -> None:
    runs = []
    for _ in range(2):
        ap = Autopilot(default_config())
        cl = Client(ap)
        offboard_climb(cl)
        runs.append(ap.vehicle.plant.p_ned_m)
    assert runs[0] == runs[1]


def test_velocity_setpoint_flies_at_that_velocity() -> None:
    ap, cl = make()

    def vel() -> None:
        cl.send(mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1100_0111, 0, 0, 0, 1.0, 0.0, -0.5,
            0, 0, 0, 0, 0))

    vel()
    assert cl.ack(ARM, 1) == ACCEPTED and cl.ack(SET_MODE, 1, 6, 0) == ACCEPTED
    for _ in range(160):
        vel()
        cl.run(0.05)
    assert ap.vehicle.plant.v_ned_m_s == pytest.approx((1.0, 0.0, -0.5), abs=0.1)


def test_attitude_quaternion_setpoint_tilts_the_vehicle() -> None:
    ap, cl = make()
    half = math.radians(10.0) / 2  # 10 deg roll
    q = [math.cos(half), math.sin(half), 0.0, 0.0]

    def att() -> None:
        cl.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, q, 0, 0, 0, 0.6))

    att()
    assert cl.ack(ARM, 1) == ACCEPTED and cl.ack(SET_MODE, 1, 6, 0) == ACCEPTED
    for _ in range(20):
        att()
        cl.run(0.05)
    assert cl.last("ATTITUDE").roll == pytest.approx(math.radians(10.0), abs=math.radians(1.0))
