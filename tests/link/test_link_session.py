"""Session: literal frames and simulated time in, events and frames out (no sockets)."""

from __future__ import annotations

import math

import pytest

from companion.link import events as ev
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.session import OffboardSession, SessionConfig
from companion.link.session_config import DEFAULT_STREAMS_OFF
from tests.link.linkfakes import FakePx4, connected_session, of_type


# ---------------------------------------------------------------- heartbeat
def test_first_tick_sends_one_onboard_controller_heartbeat() -> None:
    session, px4 = OffboardSession(), FakePx4()
    session.tick(0.0)
    (msg,) = px4.decode_sent(session)
    assert msg.get_type() == "HEARTBEAT"
    assert (msg.type, msg.autopilot) == (18, 8)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)


def test_heartbeat_is_sent_at_1_hz() -> None:
    session, px4 = OffboardSession(), FakePx4()
    for k in range(31):  # 0 .. 3.0 s in 0.1 s steps
        session.tick(k * 0.1)
    beats = [m for m in px4.decode_sent(session) if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 4  # t = 0, 1, 2, 3


def test_configured_own_system_id_is_used() -> None:
    session, px4 = OffboardSession(SessionConfig(own_sysid=245)), FakePx4()
    session.tick(0.0)
    assert px4.decode_sent(session)[0].get_srcSystem() == 245


def test_autopilot_heartbeat_connects_and_decodes_px4_mode() -> None:
    session, px4 = OffboardSession(), FakePx4()
    result = session.receive_datagram(px4.heartbeat(main=4, sub=6, armed=True), 0.0)
    assert result.from_peer
    events = session.events()
    assert of_type(events, ev.AutopilotConnected)
    (hb,) = of_type(events, ev.AutopilotHeartbeat)
    assert (hb.main_mode, hb.sub_mode, hb.mode_name, hb.armed) == (4, 6, "AUTO.LAND", True)
    assert of_type(events, ev.ModeChanged)[0].mode == "AUTO.LAND"
    assert of_type(events, ev.ArmedChanged) == [ev.ArmedChanged(True)]
    assert session.connected and session.armed and session.mode == "AUTO.LAND"


def test_heartbeat_from_another_system_is_ignored_and_counted() -> None:
    session = OffboardSession()
    result = session.receive_datagram(FakePx4(sysid=42).heartbeat(), 0.0)
    assert not result.from_peer and not session.connected
    assert session.counters["foreign_sysid"] == 1
    assert not session.datagrams_to_send()


def test_unconfigured_autopilot_id_is_adopted_from_the_first_autopilot_heartbeat() -> None:
    session = OffboardSession(SessionConfig(autopilot_sysid=None))
    gcs = MavlinkCodec(255, 1).encode(d.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert not session.receive_datagram(gcs, 0.0).from_autopilot
    px4 = FakePx4(sysid=3)
    assert session.receive_datagram(px4.heartbeat(), 0.1).from_autopilot
    assert session.autopilot_sysid == 3
    session.tick(0.2)
    session.arm(0.2)
    sent = px4.decode_sent(session)
    assert all(m.get_srcSystem() == 3 for m in sent)
    assert {m.target_system for m in sent if m.get_type() == "COMMAND_LONG"} == {3}
    assert session.send_attitude_target((0, 0, 0), 0.5, "trigger", 0.3)
    (sp,) = [m for m in px4.decode_sent(session) if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert sp.target_system == 3


def test_autopilot_lost_after_heartbeat_timeout() -> None:
    session, _ = connected_session()
    session.tick(2.0)
    assert not of_type(session.events(), ev.AutopilotLost)
    session.tick(3.5)
    (lost,) = of_type(session.events(), ev.AutopilotLost)
    assert lost.silence_s > 3.0 and not session.connected


def test_missing_heartbeats_while_state_flows_are_a_gap_not_a_loss() -> None:
    """A lossy link drops three 1 Hz heartbeats in a row while the 100 Hz state still arrives:
    a warning, once per gap, and the session stays connected; silence of both is a loss."""
    session, px4 = connected_session()
    for k in range(1, 501):  # 0.01 .. 5.0 s: state at 100 Hz, no heartbeat after t = 0.01
        session.receive_datagram(px4.local_position(10 * k), 0.01 + 0.01 * k)
        session.tick(0.01 + 0.01 * k)
    events = session.events()
    assert not of_type(events, ev.AutopilotLost) and session.connected
    gaps = [w for w in of_type(events, ev.LinkWarning) if w.kind == "heartbeat_gap"]
    assert sum(w.count for w in gaps) == 1
    session.receive_datagram(px4.heartbeat(), 5.1)  # the gap ends...
    for k in range(1, 400):  # ...and a second one begins (state still flowing)
        session.receive_datagram(px4.local_position(5100 + 10 * k), 5.1 + 0.01 * k)
        session.tick(5.1 + 0.01 * k)
    gaps = [w for w in of_type(session.events(), ev.LinkWarning) if w.kind == "heartbeat_gap"]
    assert sum(w.count for w in gaps) == 1
    session.tick(12.5)  # state silent too (since 9.09 s), for longer than the timeout: lost
    (lost,) = of_type(session.events(), ev.AutopilotLost)
    assert not session.connected


# ---------------------------------------------------------------- streams
def test_streams_are_requested_one_at_a_time_after_the_heartbeat() -> None:
    session, px4 = OffboardSession(), FakePx4()
    session.tick(0.0)
    px4.decode_sent(session)
    session.receive_datagram(px4.heartbeat(), 0.1)
    requested = []
    for _ in range(100):
        sent = [m for m in px4.decode_sent(session) if m.get_type() == "COMMAND_LONG"]
        if not sent:
            break
        (cmd,) = sent
        assert cmd.command == 511 and (cmd.target_system, cmd.target_component) == (1, 1)
        requested.append((int(cmd.param1), cmd.param2))
        session.receive_datagram(px4.ack(511), 0.2)
    wanted, off = requested[:5], requested[5:]
    rates = dict(wanted)
    assert set(rates) == {32, 31, 242, 49, 245}  # first what the flight waits for
    assert rates[32] <= 10_000 and rates[31] <= 10_000  # >= 100 Hz
    assert off == [(m, -1.0) for m in DEFAULT_STREAMS_OFF]  # then the unused ones switched off
    acks = of_type(session.events(), ev.CommandAck)
    assert len(acks) == 5 + len(DEFAULT_STREAMS_OFF) and all(a.accepted for a in acks)


def test_silent_fast_stream_is_requested_again() -> None:
    session, px4 = connected_session()
    session.receive_datagram(px4.heartbeat(), 1.0)
    session.tick(2.5)
    sent = px4.decode_sent(session)
    assert any(m.get_type() == "COMMAND_LONG" and m.command == 511 for m in sent)
    assert session.counters["stream_missing"] == 1


# ---------------------------------------------------------------- commands
def _commands(msgs: list) -> list:
    """COMMAND_LONGs other than stream (re-)requests."""
    return [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command != 511]


def test_command_is_retried_every_half_second_then_times_out() -> None:
    session, px4 = connected_session()
    session.arm(0.0)
    times = [0.0]
    sent = _commands(px4.decode_sent(session))
    for k in range(1, 40):
        session.tick(k * 0.1)
        new = _commands(px4.decode_sent(session))
        if new:
            times.append(round(k * 0.1, 3))
        sent += new
    assert [m.command for m in sent] == [400] * 5
    assert [m.confirmation for m in sent] == [0, 1, 2, 3, 4]
    assert times == [0.0, 0.5, 1.0, 1.5, 2.0]
    (timeout,) = of_type(session.events(), ev.CommandTimeout)
    assert timeout.command_name == "MAV_CMD_COMPONENT_ARM_DISARM" and timeout.attempts == 5


def test_accepted_ack_stops_retries() -> None:
    session, px4 = connected_session()
    session.arm(0.0)
    px4.decode_sent(session)
    session.receive_datagram(px4.ack(400, 0), 0.1)
    (ack,) = of_type(session.events(), ev.CommandAck)
    assert ack.accepted and ack.result_name == "MAV_RESULT_ACCEPTED"
    session.tick(1.0)
    assert not _commands(px4.decode_sent(session))


@pytest.mark.parametrize(
    ("result", "name"),
    [(1, "MAV_RESULT_TEMPORARILY_REJECTED"), (2, "MAV_RESULT_DENIED"), (4, "MAV_RESULT_FAILED")],
)
def test_rejection_is_reported_with_its_result_name(result: int, name: str) -> None:
    session, px4 = connected_session()
    session.set_mode_offboard(0.0)
    session.receive_datagram(px4.ack(176, result), 0.1)
    (ack,) = of_type(session.events(), ev.CommandAck)
    assert not ack.accepted and ack.result == result and ack.result_name == name


def test_in_progress_ack_waits_without_retrying() -> None:
    session, px4 = connected_session()
    session.arm(0.0)
    px4.decode_sent(session)
    session.receive_datagram(px4.ack(400, 5), 0.1)
    session.tick(1.5)
    assert not _commands(px4.decode_sent(session))
    session.receive_datagram(px4.ack(400, 0), 1.6)
    assert of_type(session.events(), ev.CommandAck)[0].accepted


def test_ack_addressed_to_someone_else_is_ignored() -> None:
    session, px4 = connected_session()
    session.arm(0.0)
    session.receive_datagram(px4.ack(400, 0, target_system=255, target_component=190), 0.1)
    assert not of_type(session.events(), ev.CommandAck)
    assert session.pending_commands(400) == 1


def test_disarm_supersedes_a_pending_arm() -> None:
    session, px4 = connected_session()
    session.arm(0.0)
    session.disarm(0.1)
    assert session.pending_commands(400) == 1
    assert [m.param1 for m in _commands(px4.decode_sent(session))] == [1.0, 0.0]


@pytest.mark.parametrize(
    ("method", "params"),
    [
        ("set_mode_offboard", (1.0, 6.0, 0.0)),
        ("set_mode_land", (1.0, 4.0, 6.0)),
        ("set_mode_hold", (1.0, 4.0, 3.0)),
        ("arm", (1.0, 0.0, 0.0)),
        ("disarm", (0.0, 0.0, 0.0)),
    ],
)
def test_mode_and_arm_commands_carry_px4_parameters(method: str, params: tuple) -> None:
    session, px4 = connected_session()
    getattr(session, method)(0.0)
    (cmd,) = _commands(px4.decode_sent(session))
    assert (cmd.param1, cmd.param2, cmd.param3) == params
    assert cmd.param2 != 6 << 16


# ---------------------------------------------------------------- setpoints
def test_setpoint_encodes_rates_and_thrust_with_type_mask_128() -> None:
    session, px4 = connected_session()
    assert session.send_attitude_target((0.1, -0.2, 0.3), 0.55, "trigger", 0.5)
    out = session.datagrams_to_send()
    assert len(out) == 1 and out[0].cause == "trigger" and len(out[0].data) == 51
    msg = px4.rx.decode(out[0].data).frames[0].msg
    assert msg.type_mask == 128 and list(msg.q) == [1.0, 0.0, 0.0, 0.0]
    assert (msg.target_system, msg.target_component) == (1, 1)
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == pytest.approx((0.1, -0.2, 0.3))
    assert msg.thrust == pytest.approx(0.55)


nan, inf = math.nan, math.inf


@pytest.mark.parametrize(
    ("omega", "thrust", "kind"),
    [
        ((nan, 0.0, 0.0), 0.5, "setpoint_non_finite"),
        ((0.0, inf, 0.0), 0.5, "setpoint_non_finite"),
        ((0.0, 0.0, 0.0), nan, "setpoint_non_finite"),
        ((0.0, 0.0), 0.5, "setpoint_non_finite"),
        ((0.0, 0.0, 0.0), 1.01, "setpoint_thrust_range"),
        ((0.0, 0.0, 0.0), -0.1, "setpoint_thrust_range"),
        ((1e39, 0.0, 0.0), 0.5, "setpoint_rate_range"),
    ],
)
def test_bad_setpoints_are_refused_counted_and_never_sent(omega, thrust, kind) -> None:
    session, _ = connected_session()
    assert session.send_attitude_target(omega, thrust, "trigger", 0.5) is False
    assert session.datagrams_to_send() == []
    assert session.counters[kind] == 1 and session.setpoints_sent == 0


def test_setpoint_before_any_autopilot_is_refused() -> None:
    session = OffboardSession()
    assert not session.send_attitude_target((0, 0, 0), 0.5, "trigger", 0.0)
    assert session.counters["setpoint_no_autopilot"] == 1


def test_offboard_entry_sequence() -> None:
    """Stream setpoints ~1 s, then DO_SET_MODE(1, 6), then arm, as PX4 requires."""
    session, px4 = connected_session()
    t = 0.0
    while not session.offboard_entry_ready(t):
        assert session.send_attitude_target((0, 0, 0), 0.0, "entry", t)
        t = round(t + 0.05, 3)
    assert t == pytest.approx(1.0)
    session.set_mode_offboard(t)
    session.receive_datagram(px4.ack(176, 0), t + 0.01)
    session.receive_datagram(px4.heartbeat(main=6, sub=0), t + 0.02)
    session.arm(t + 0.03)
    session.receive_datagram(px4.ack(400, 0), t + 0.04)
    session.receive_datagram(px4.heartbeat(main=6, sub=0, armed=True), t + 0.05)
    events = session.events()
    assert [a.command for a in of_type(events, ev.CommandAck)] == [176, 400]
    assert of_type(events, ev.ModeChanged)[-1].mode == "OFFBOARD"
    assert of_type(events, ev.ArmedChanged) == [ev.ArmedChanged(True)]
    sent = px4.decode_sent(session)
    kinds = [m.get_type() for m in sent if m.get_type() != "HEARTBEAT"]
    assert kinds[:20] == ["SET_ATTITUDE_TARGET"] * 20 and kinds[20:] == ["COMMAND_LONG"] * 2


def test_gap_in_setpoints_restarts_the_entry_stream() -> None:
    session, _ = connected_session()
    for k in range(21):
        session.send_attitude_target((0, 0, 0), 0.0, "entry", k * 0.05)
    assert session.offboard_entry_ready(1.0)
    assert not session.offboard_entry_ready(1.7)
    session.send_attitude_target((0, 0, 0), 0.0, "entry", 1.7)
    assert not session.offboard_entry_ready(1.75)


# ---------------------------------------------------------------- samples
def test_local_position_and_attitude_become_events() -> None:
    session, px4 = connected_session()
    session.receive_datagram(px4.local_position(1000, (1, 2, -3), (0.1, 0.2, 0.3)), 0.1)
    session.receive_datagram(px4.attitude(1000, (0.0, 0.0, 0.0, 2.0), (0.1, 0.2, 0.3)), 0.1)
    lp = of_type(session.events(), ev.LocalPosition)
    (lp,) = lp
    assert lp.p_ned_m == (1.0, 2.0, -3.0) and lp.v_ned_m_s == pytest.approx((0.1, 0.2, 0.3))


@pytest.mark.parametrize(
    ("frame", "kind"),
    [
        (lambda p: p.local_position(2000, (1e9, 0, 0)), "invalid_local_position"),
        (lambda p: p.local_position(2000, (0, 0, 0), (0, 0, 5e3)), "invalid_local_position"),
        (lambda p: p.attitude(2000, (0, 0, 0, 0)), "invalid_attitude"),
        (lambda p: p.attitude(2000, (1, 0, 0, 0), (500, 0, 0)), "invalid_attitude"),
        (lambda p: p.local_position(2000, (math.nan, 0, 0)), "non_finite"),
        (lambda p: p.local_position(999), "time_backwards"),
        (lambda p: p.local_position(1000), "duplicate_time"),
    ],
)
def test_absurd_samples_never_become_events(frame, kind) -> None:
    session, px4 = connected_session()
    session.receive_datagram(px4.local_position(1000), 0.1)
    session.receive_datagram(px4.attitude(1000), 0.1)
    session.events()
    session.receive_datagram(frame(px4), 0.2)
    events = session.events()
    assert not of_type(events, ev.LocalPosition) and not of_type(events, ev.AttitudeQuaternion)
    assert session.counters[kind] == 1
    assert any(isinstance(e, ev.LinkWarning) and e.kind == kind for e in events)


def test_reboot_is_detected_and_blocks_setpoints_until_acknowledged() -> None:
    session, px4 = connected_session()
    session.receive_datagram(px4.local_position(60_000), 0.1)
    session.receive_datagram(px4.local_position(500), 0.2)
    events = session.events()
    assert of_type(events, ev.AutopilotRebooted) == [ev.AutopilotRebooted(60_000, 500)]
    assert of_type(events, ev.LocalPosition)[-1].time_boot_ms == 500
    assert not session.send_attitude_target((0, 0, 0), 0.5, "trigger", 0.3)
    assert session.counters["setpoint_after_reboot"] == 1
    sent = px4.decode_sent(session)
    assert any(m.get_type() == "COMMAND_LONG" and m.command == 511 for m in sent)  # streams again
    assert not any(m.get_type() == "COMMAND_LONG" and m.command in (176, 400) for m in sent)
    session.acknowledge_reboot()
    assert session.send_attitude_target((0, 0, 0), 0.5, "trigger", 0.4)


def test_landed_state_is_emitted_on_change_only() -> None:
    session, px4 = connected_session()
    for t, state in enumerate([1, 1, 2, 2, 4]):
        session.receive_datagram(px4.frame(d.MAVLink_extended_sys_state_message(0, state)), t)
    states = of_type(session.events(), ev.LandedState)
    assert [s.name for s in states] == [
        "MAV_LANDED_STATE_ON_GROUND", "MAV_LANDED_STATE_IN_AIR", "MAV_LANDED_STATE_LANDING"
    ]
    assert states[0].on_ground and session.landed_state == 4


# ---------------------------------------------------------------- target
ORIGIN = (473977420, 85455940, 488_000)  # 1e-7 deg, 1e-7 deg, mm


def _with_origin(target_sysid: int = 2) -> tuple[OffboardSession, FakePx4]:
    session, px4 = connected_session(SessionConfig(target_sysid=target_sysid))
    session.receive_datagram(px4.frame(d.MAVLink_gps_global_origin_message(*ORIGIN, 0)), 0.1)
    assert of_type(session.events(), ev.GpsOrigin)
    return session, px4


def _follow_target(sysid: int, lat_e7: int, lon_e7: int, alt_m: float, stamp_ms: int = 1000) -> bytes:
    msg = d.MAVLink_follow_target_message(
        stamp_ms, 1, lat_e7, lon_e7, alt_m, [0] * 3, [0] * 3, [1, 0, 0, 0], [0] * 3, [0] * 3, 0
    )
    return MavlinkCodec(sysid, 1).encode(msg)


def test_follow_target_of_the_target_system_becomes_a_local_report() -> None:
    session, _ = _with_origin()
    result = session.receive_datagram(_follow_target(2, ORIGIN[0] + 1000, ORIGIN[1], 498.0), 5.0)
    assert result.from_target and not result.from_autopilot
    (rep,) = of_type(session.events(), ev.TargetReport)
    n, e, down = rep.p_ned_m
    assert n == pytest.approx(11.12, abs=0.05) and abs(e) < 1e-3 and down == pytest.approx(-10.0, abs=0.01)
    assert (rep.time_s, rep.time_source, rep.receive_time_s) == (1.0, "sender", 5.0)


def test_follow_target_of_another_system_is_ignored_and_counted() -> None:
    session, _ = _with_origin(target_sysid=2)
    result = session.receive_datagram(_follow_target(66, ORIGIN[0], ORIGIN[1], 488.0), 1.0)
    assert not result.from_peer and not of_type(session.events(), ev.TargetReport)
    assert session.counters["foreign_follow_target"] == 1


def test_follow_target_without_origin_keeps_geodetic_only_and_without_stamp_uses_receive_time() -> None:
    session, _ = connected_session(SessionConfig(target_sysid=2))
    session.receive_datagram(_follow_target(2, ORIGIN[0], ORIGIN[1], 488.0, stamp_ms=0), 7.0)
    (rep,) = of_type(session.events(), ev.TargetReport)
    assert rep.p_ned_m is None and rep.lat_deg == pytest.approx(47.397742)
    assert (rep.time_s, rep.time_source) == (7.0, "receive")


def test_home_position_defines_the_origin_when_no_gps_origin() -> None:
    session, _ = connected_session(SessionConfig(target_sysid=2))
    home = d.MAVLink_home_position_message(*ORIGIN, 10.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0)
    session.receive_datagram(FakePx4().frame(home), 0.1)
    assert of_type(session.events(), ev.HomePosition)
    session.receive_datagram(_follow_target(2, ORIGIN[0], ORIGIN[1], 488.0), 0.2)
    (rep,) = of_type(session.events(), ev.TargetReport)
    assert rep.p_ned_m == pytest.approx((10.0, 0.0, 0.0), abs=1e-3)


def test_local_position_of_the_target_system_is_a_target_report() -> None:
    session, _ = connected_session(SessionConfig(target_sysid=2))
    frame = MavlinkCodec(2, 1).encode(d.MAVLink_local_position_ned_message(2500, 5, 6, -7, 0, 0, 0))
    session.receive_datagram(frame, 3.0)
    (rep,) = of_type(session.events(), ev.TargetReport)
    assert rep.p_ned_m == (5.0, 6.0, -7.0) and rep.time_s == 2.5
    assert not of_type(session.events(), ev.LocalPosition)


# ---------------------------------------------------------------- bad input
def test_garbage_never_counts_as_from_peer_and_warnings_are_rate_limited() -> None:
    session, _ = connected_session()
    warnings = []
    for k in range(100):
        assert not session.receive_datagram(b"\x00garbage", 1.0 + k * 0.01).from_peer
        warnings += of_type(session.events(), ev.LinkWarning)
    session.tick(2.5)
    warnings += of_type(session.events(), ev.LinkWarning)
    warnings = [w for w in warnings if w.kind == "garbage"]
    assert len(warnings) == 2
    assert sum(w.count for w in warnings) == 100
    assert session.counters["garbage"] == 100


# ---------------------------------------------------------------- signing
def test_signed_session_signs_everything_and_ignores_unsigned_telemetry() -> None:
    key = bytes(range(32))
    session, px4 = OffboardSession(), FakePx4()
    session.codec.enable_signing(key, timestamp_10us=1, require_signed=True)
    px4.codec.enable_signing(key, timestamp_10us=5)
    px4.rx.enable_signing(key, timestamp_10us=0, require_signed=True)
    assert not session.receive_datagram(FakePx4().heartbeat(), 0.0).from_autopilot  # unsigned
    assert session.counters["unsigned"] == 1 and not session.connected
    assert session.receive_datagram(px4.heartbeat(), 0.1).from_autopilot
    session.tick(0.2)
    sent = session.datagrams_to_send()
    assert sent and all(px4.rx.decode(o.data).frames[0].signed for o in sent)


@pytest.mark.parametrize("hz, interval_us", [(100.0, 10_000), (250.0, 4_000)])
def test_the_configs_state_stream_rate_is_what_the_session_requests(hz, interval_us) -> None:
    from companion.app import session_config
    from companion.config import load_config, replace_section

    cfg = replace_section(load_config("configs/mock_case2.toml"), "flight", state_stream_hz=hz)
    session, px4 = OffboardSession(session_config(cfg)), FakePx4()
    session.tick(0.0)
    session.receive_datagram(px4.heartbeat(), 0.1)
    requested = {}
    for _ in range(12):
        sent = [m for m in px4.decode_sent(session) if m.get_type() == "COMMAND_LONG"]
        if not sent:
            break
        requested[int(sent[0].param1)] = sent[0].param2
        session.receive_datagram(px4.ack(511), 0.2)
    assert requested[32] == requested[31] == interval_us  # LOCAL_POSITION_NED, ATTITUDE_QUATERNION
    assert requested[30] == -1  # ATTITUDE, unused, switched off
