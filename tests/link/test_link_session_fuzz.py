"""Property tests: no datagram crashes the session, vanishes uncounted, or yields a bad sample."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from companion.link import events as ev
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.session import SessionConfig
from tests.link.linkfakes import FakePx4, connected_session

floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


def _valid_frames() -> st.SearchStrategy[bytes]:
    px4 = FakePx4()
    lpn = st.builds(
        lambda t, p, v: px4.local_position(t, p, v),
        st.integers(0, 2**32 - 1), st.tuples(floats, floats, floats), st.tuples(floats, floats, floats),
    )
    att = st.builds(
        lambda t, q, w: px4.attitude(t, q, w),
        st.integers(0, 2**32 - 1), st.tuples(floats, floats, floats, floats), st.tuples(floats, floats, floats),
    )
    ft = st.builds(
        lambda sysid, t, lat, lon, alt: MavlinkCodec(sysid, 1).encode(
            d.MAVLink_follow_target_message(t, 1, lat, lon, alt, [0] * 3, [0] * 3, [1, 0, 0, 0], [0] * 3, [0] * 3, 0)
        ),
        st.sampled_from([2, 3]), st.integers(0, 2**40), st.integers(-2**31, 2**31 - 1),
        st.integers(-2**31, 2**31 - 1), floats,
    )
    hb = st.builds(lambda m, s, a: px4.heartbeat(m, s, a), st.integers(0, 255), st.integers(0, 255), st.booleans())
    ack = st.builds(lambda c, r: px4.ack(c, r), st.sampled_from([176, 400, 511, 7]), st.integers(0, 255))
    return st.one_of(lpn, att, ft, hb, ack)


def _mutate(data: bytes, pos: int, val: int) -> bytes:
    buf = bytearray(data)
    if buf:
        buf[pos % len(buf)] ^= val
    return bytes(buf)


datagram = st.one_of(
    st.binary(max_size=300),
    _valid_frames(),
    st.builds(_mutate, _valid_frames(), st.integers(0, 300), st.integers(1, 255)),
    st.builds(lambda a, b, cut: (a + b)[: cut], _valid_frames(), _valid_frames(), st.integers(0, 200)),
)


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


@settings(max_examples=150, deadline=None, database=None)
@given(st.lists(datagram, min_size=1, max_size=25))
def test_session_never_raises_and_emits_only_finite_samples(datagrams: list[bytes]) -> None:
    session, _ = connected_session(SessionConfig(target_sysid=2))
    session.receive_datagram(
        FakePx4().frame(d.MAVLink_gps_global_origin_message(473977420, 85455940, 488000, 0)), 0.0
    )
    for k, data in enumerate(datagrams):
        result = session.receive_datagram(data, 0.1 + 0.01 * k)
        assert result.errors or result.frames  # nothing vanishes uncounted
        session.tick(0.1 + 0.01 * k)
    for event in session.events():
        if isinstance(event, ev.LocalPosition):
            assert _finite(event.p_ned_m + event.v_ned_m_s)
            assert max(abs(c) for c in event.p_ned_m) <= ev.MAX_POSITION_M
        elif isinstance(event, ev.AttitudeQuaternion):
            assert _finite(event.q_wxyz + event.omega_frd_rad_s)
            assert abs(math.sqrt(sum(c * c for c in event.q_wxyz)) - 1.0) < 1e-9
        elif isinstance(event, ev.TargetReport):
            assert event.sysid == 2
            assert event.p_ned_m is None or _finite(event.p_ned_m)


@settings(max_examples=200, deadline=None, database=None)
@given(st.tuples(floats, floats, floats), floats)
def test_only_finite_in_range_setpoints_are_ever_sent(omega, thrust) -> None:
    session, px4 = connected_session()
    ok = session.send_attitude_target(omega, thrust, "trigger", 0.5)
    sent = [m for m in px4.decode_sent(session) if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert ok == bool(sent)
    for m in sent:
        assert _finite((m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust))
        assert 0.0 <= m.thrust <= 1.0
    if not ok:
        assert sum(v for k, v in session.counters.items() if k.startswith("setpoint_")) == 1
