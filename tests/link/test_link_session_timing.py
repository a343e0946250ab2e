"""Session: TIMESYNC exchanges and ATTITUDE_TARGET echoes from literal frames (no sockets)."""

from __future__ import annotations

import pytest

from companion.link import events as ev
from companion.link.codec import dialect as d
from companion.link.session import SessionConfig
from companion.link.timesync import TimesyncParams
from tests.link.linkfakes import connected_session, of_type


def test_connected_session_sends_timesync_requests_at_the_configured_period() -> None:
    session, px4 = connected_session(SessionConfig(timesync_period_s=0.5))
    for k in range(11):  # 0.1 .. 1.1 s
        session.tick(0.1 + 0.1 * k)
    reqs = [m for m in px4.decode_sent(session) if m.get_type() == "TIMESYNC"]
    assert len(reqs) == 3 and all(m.tc1 == 0 for m in reqs)
    assert [m.ts1 for m in reqs] == [100_000_000, 600_000_000, 1_100_000_000]


def test_timesync_off_sends_none() -> None:
    session, px4 = connected_session(SessionConfig(timesync_period_s=0.0))
    for k in range(30):
        session.tick(0.1 * k)
    assert not [m for m in px4.decode_sent(session) if m.get_type() == "TIMESYNC"]


def test_answer_becomes_link_timing_and_telemetry_gets_its_age() -> None:
    session, px4 = connected_session()
    session.timesync.p = TimesyncParams(delay_min_samples=1)
    session.tick(1.0)
    (req,) = [m for m in px4.decode_sent(session) if m.get_type() == "TIMESYNC"]
    # PX4 at boot time 20.05 s when the request arrives, answer received at 1.1 s
    session.receive_datagram(px4.frame(d.MAVLink_timesync_message(20_050_000_000, req.ts1)), 1.1)
    (lt,) = of_type(session.events(), ev.LinkTiming)
    assert lt.rtt_s == pytest.approx(0.1) and lt.used == "filter"
    assert lt.offset_s == pytest.approx(19.0) and lt.clock_rate == 1.0
    session.receive_datagram(px4.local_position(20_100), 1.13)  # stamped at local 1.1 s
    assert session.timesync.delays_s == [pytest.approx(0.03, abs=1e-6)]
    s = session.timesync.summary()
    assert s["rtt_ms"]["median"] == pytest.approx(100.0) and s["link_delay_ms"]["n"] == 1


def test_stray_answer_is_counted_and_px4s_own_request_ignored() -> None:
    session, px4 = connected_session()
    session.receive_datagram(px4.frame(d.MAVLink_timesync_message(5, 12345)), 1.0)
    session.receive_datagram(px4.frame(d.MAVLink_timesync_message(0, 777)), 1.0)
    assert session.counters.get("timesync_unmatched") == 1
    assert not of_type(session.events(), ev.LinkTiming)
    assert not [m for m in px4.decode_sent(session) if m.get_type() == "TIMESYNC" and m.ts1 == 777]


def test_attitude_target_becomes_an_echo_event_and_bad_values_are_counted() -> None:
    session, px4 = connected_session()
    msg = d.MAVLink_attitude_target_message(100, 0, [1, 0, 0, 0], 0.5, -0.25, 0.125, 0.4)
    session.receive_datagram(px4.frame(msg), 1.0)
    (echo,) = of_type(session.events(), ev.AttitudeTargetEcho)
    assert echo.omega_frd_rad_s == (0.5, -0.25, 0.125)
    bad = d.MAVLink_attitude_target_message(100, 0, [1, 0, 0, 0], float("nan"), 0, 0, 0.4)
    session.receive_datagram(px4.frame(bad), 1.0)
    assert not of_type(session.events(), ev.AttitudeTargetEcho)
    assert session.counters["invalid_attitude_target"] == 1
