"""What a real PX4 sends that ``common`` did not cover (issue 12, item 6), fed as literal bytes.

The hex frames below were captured from PX4 SITL (SIH, PX4 main of March 2026) on its onboard
link: one CURRENT_MODE, and the two COMMAND_ACKs PX4 sent 0.1 ms apart for one DO_SET_MODE
(AUTO.LOITER) from 1/191 (sequence numbers 63 and 64, payloads identical).
"""

from __future__ import annotations

import pytest

from companion.link import events as ev
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.commands import Commander
from companion.link.session import OffboardSession, SessionConfig
from companion.link.session_config import DEFAULT_STREAMS_OFF, DEFAULT_STREAMS_US, FAST_STREAMS
from tests.link.linkfakes import connected_session, of_type

PX4_CURRENT_MODE = bytes.fromhex("fd080000360101b401000000040300000403b23b")
PX4_SET_MODE_ACK_1 = bytes.fromhex("fd0a00003f01014d0000b00000000000000001bf46f1")
PX4_SET_MODE_ACK_2 = bytes.fromhex("fd0a00004001014d0000b00000000000000001bfb43b")


def _ack_frame(codec: MavlinkCodec, command: int, result: int) -> bytes:
    return codec.encode(d.MAVLink_command_ack_message(command, result, 0, 0, 1, 191))


# ---------------------------------------------------------------- dialect
def test_px4_current_mode_decodes_instead_of_counting_unknown() -> None:
    codec = MavlinkCodec()
    result = codec.decode(PX4_CURRENT_MODE)
    assert result.errors == ()
    (frame,) = result.frames
    assert (frame.msgid, frame.name, frame.sysid, frame.compid) == (436, "CURRENT_MODE", 1, 1)
    assert frame.msg.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER, PX4's layout
    assert frame.msg.intended_custom_mode == frame.msg.custom_mode
    assert codec.bad_counts["unknown_msgid"] == 0


def test_available_modes_decodes() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec()
    msg = d.MAVLink_available_modes_message(4, 1, 1, (4 << 16) | (3 << 24), 0, b"Hold")
    (frame,) = rx.decode(tx.encode(msg)).frames
    assert (frame.msgid, frame.name) == (435, "AVAILABLE_MODES")


def test_every_common_message_is_unchanged_in_the_codec_dialect() -> None:
    from pymavlink.dialects.v20 import common

    for msgid, cls in common.mavlink_map.items():
        ours = d.mavlink_map[msgid]
        assert (ours.crc_extra, ours.fieldnames) == (cls.crc_extra, cls.fieldnames), cls.msgname


def test_px4_current_mode_reaches_the_session_as_autopilot_traffic() -> None:
    session, _ = connected_session()
    result = session.receive_datagram(PX4_CURRENT_MODE, 1.0)
    assert result.from_autopilot and not result.errors
    assert "unknown_msgid" not in session.counters


# ---------------------------------------------------------------- duplicate ACKs
def test_px4s_second_ack_of_one_set_mode_is_dropped_quietly() -> None:
    session, _ = connected_session()
    session.set_mode_hold(1.0)
    session.receive_datagram(PX4_SET_MODE_ACK_1, 1.0001)
    session.receive_datagram(PX4_SET_MODE_ACK_2, 1.0002)
    session.tick(3.0)
    events = session.events()
    (ack,) = of_type(events, ev.CommandAck)
    assert ack.accepted and ack.command == 176
    assert session.duplicate_acks == 1
    assert "unexpected_ack" not in session.counters
    assert not [w for w in of_type(events, ev.LinkWarning) if w.kind == "unexpected_ack"]


def test_an_ack_with_another_result_than_the_final_one_is_unexpected() -> None:
    session, px4 = connected_session()
    session.set_mode_hold(1.0)
    session.receive_datagram(PX4_SET_MODE_ACK_1, 1.0)
    session.receive_datagram(_ack_frame(px4.codec, 176, 2), 1.01)  # DENIED after ACCEPTED
    assert session.counters["unexpected_ack"] == 1 and session.duplicate_acks == 0


def test_a_repeat_after_the_window_is_unexpected() -> None:
    session, _ = connected_session(SessionConfig(duplicate_ack_window_s=0.5))
    session.set_mode_hold(1.0)
    session.receive_datagram(PX4_SET_MODE_ACK_1, 1.0)
    session.receive_datagram(PX4_SET_MODE_ACK_2, 1.6)
    assert session.counters["unexpected_ack"] == 1 and session.duplicate_acks == 0


def test_an_ack_nobody_asked_for_is_still_unexpected() -> None:
    session, _ = connected_session()
    session.receive_datagram(PX4_SET_MODE_ACK_1, 1.0)
    assert session.counters["unexpected_ack"] == 1 and session.duplicate_acks == 0


@pytest.mark.parametrize(("result", "dt_s", "window_s", "duplicate"), [
    (0, 0.0, 1.0, True), (0, 1.0, 1.0, True), (0, 1.01, 1.0, False), (4, 0.1, 1.0, False),
    (0, -0.1, 1.0, False), (0, 0.0, 0.0, True),
])
def test_commander_tells_a_duplicate_by_command_result_and_time(
        result: int, dt_s: float, window_s: float, duplicate: bool) -> None:
    c = Commander(1, 1, duplicate_window_s=window_s)
    c.submit(176, (1, 4, 3), 0.0)
    c.on_ack(176, 0, 5.0)
    assert not c.expects(176)
    assert c.is_duplicate(176, result, 5.0 + dt_s) is duplicate
    assert not c.is_duplicate(400, 0, 5.0)


def test_reboot_forgets_final_acks() -> None:
    c = Commander(1, 1)
    c.submit(176, (1, 4, 3), 0.0)
    c.on_ack(176, 0, 1.0)
    c.clear()
    assert not c.is_duplicate(176, 0, 1.0)


# ---------------------------------------------------------------- streams switched off
def _stream_requests(session: OffboardSession, px4) -> list[tuple[int, float]]:
    out = []
    for _ in range(200):
        sent = [m for m in px4.decode_sent(session) if m.get_type() == "COMMAND_LONG"]
        if not sent:
            break
        out += [(int(m.param1), m.param2) for m in sent]
        session.receive_datagram(px4.ack(511), 0.2)
    return out


def test_the_off_list_is_a_session_config_value() -> None:
    from tests.link.linkfakes import FakePx4

    for off in ((), (331,), (331, 36)):
        session, px4 = OffboardSession(SessionConfig(streams_off=off)), FakePx4()
        session.tick(0.0)
        session.receive_datagram(px4.heartbeat(), 0.1)
        requests = _stream_requests(session, px4)
        assert requests[len(DEFAULT_STREAMS_US):] == [(m, -1.0) for m in off]


def test_a_stream_listed_in_streams_us_is_not_requested_twice() -> None:
    from tests.link.linkfakes import FakePx4

    cfg = SessionConfig(streams_us=DEFAULT_STREAMS_US + ((331, -1),), streams_off=(331, 36))
    session, px4 = OffboardSession(cfg), FakePx4()
    session.tick(0.0)
    session.receive_datagram(px4.heartbeat(), 0.1)
    ids = [m for m, _ in _stream_requests(session, px4)]
    assert ids.count(331) == 1 and ids[-1] == 36


def test_a_stream_cannot_be_both_wanted_and_off() -> None:
    with pytest.raises(ValueError, match="wanted and switched off"):
        SessionConfig(streams_off=(d.MAVLINK_MSG_ID_LOCAL_POSITION_NED,))


def test_default_off_list_spares_what_the_flight_and_later_work_read() -> None:
    kept = {m for m, _ in DEFAULT_STREAMS_US} | set(FAST_STREAMS) | {
        d.MAVLINK_MSG_ID_HEARTBEAT, d.MAVLINK_MSG_ID_COMMAND_ACK, d.MAVLINK_MSG_ID_ATTITUDE_TARGET,
        d.MAVLINK_MSG_ID_CURRENT_MODE, d.MAVLINK_MSG_ID_SYS_STATUS, d.MAVLINK_MSG_ID_TIMESYNC}
    assert not kept & set(DEFAULT_STREAMS_OFF)
    assert d.MAVLINK_MSG_ID_ODOMETRY in DEFAULT_STREAMS_OFF
    assert len(set(DEFAULT_STREAMS_OFF)) == len(DEFAULT_STREAMS_OFF)
