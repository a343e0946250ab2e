"""The downlink plan: frame sizes, rates within the budget, refusal, what goes off."""

from __future__ import annotations

import pytest

from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.downlink import (
    EXTRA_STREAMS_OFF,
    LinkBudgetError,
    frame_bytes,
    plan_downlink,
    reserved_setpoints_hz,
)
from companion.link.session_config import DEFAULT_STREAMS_OFF

LPN, AQ = d.MAVLINK_MSG_ID_LOCAL_POSITION_NED, d.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


@pytest.mark.parametrize(("msg", "size"), [
    (d.MAVLink_local_position_ned_message(1, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0), 40),
    (d.MAVLink_set_attitude_target_message(1, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.5), 51),
])
def test_frame_size_is_the_encoded_size_at_full_payload(msg, size: int) -> None:
    assert frame_bytes(msg.get_msgId()) == size == len(MavlinkCodec(1, 1).encode(msg))


def test_a_wide_link_keeps_the_requested_state_rate() -> None:
    p = plan_downlink(1e6, 0.5, 100.0, 50.0, 12.0, 1.0)
    assert p.state_hz == 100.0 and not p.limited
    assert dict(p.streams_us)[LPN] == dict(p.streams_us)[AQ] == 10_000
    assert dict(p.streams_us)[d.MAVLINK_MSG_ID_ATTITUDE_TARGET] == 100_000


@pytest.mark.parametrize("share", [0.3, 0.6, 1.0])
def test_a_narrow_link_lowers_the_state_rate_to_fit_the_share(share: float) -> None:
    p = plan_downlink(20_000, share, 200.0, 10.0, 12.0, 1.0)
    assert p.limited and p.state_hz < 200.0
    assert p.uplink_bytes_s + p.downlink_bytes_s <= share * 20_000 + 1e-6
    # one more microsecond of rate would not fit: the plan uses what the budget allows
    assert p.uplink_bytes_s + p.downlink_bytes_s > share * 20_000 - (40 + 60) * 1.0


def test_refuses_with_one_line_when_the_minimum_state_rate_cannot_fit() -> None:
    with pytest.raises(LinkBudgetError, match="link budget too small") as e:
        plan_downlink(5760, 0.6, 100.0, 50.0, 12.0, 1.0)
    assert "\n" not in str(e.value)


def test_everything_else_is_switched_off_and_nothing_wanted_is() -> None:
    p = plan_downlink(1e6, 1.0, 100.0, 50.0, 12.0, 1.0)
    wanted = {m for m, _ in p.streams_us}
    assert not wanted & set(p.streams_off)
    assert set(DEFAULT_STREAMS_OFF) | set(EXTRA_STREAMS_OFF) == set(p.streams_off)
    assert d.MAVLINK_MSG_ID_SYS_STATUS in p.streams_off and d.MAVLINK_MSG_ID_HEARTBEAT not in p.streams_off


def test_reserved_setpoint_rate() -> None:
    assert reserved_setpoints_hz("periodic", 50.0, 0.0) == 50.0
    assert reserved_setpoints_hz("event", 50.0, 0.0) == 12.0
    assert reserved_setpoints_hz("event", 50.0, 7.0) == 7.0


def test_the_run_uses_the_plan_and_refuses_a_link_too_narrow_in_one_line(tmp_path) -> None:
    from companion.app import RunError, RunRequest, downlink_plan, run_flight, session_config
    from companion.config import load_config, replace_section
    from companion.flight import FlightOptions
    from sitl_mock.launch import free_udp_ports

    cfg = load_config("configs/mock_case2.toml")
    assert downlink_plan(cfg) is None  # no [link]: the streams of today
    wide = replace_section(cfg, "link", capacity_bytes_s=1e6, max_share=0.5)
    plan = downlink_plan(wide)
    sc = session_config(wide, plan)
    assert plan is not None and sc.streams_us == plan.streams_us and sc.streams_off == plan.streams_off
    narrow = replace_section(cfg, "link", capacity_bytes_s=5760.0, max_share=0.6)
    req = RunRequest(f"udpin:127.0.0.1:{free_udp_ports(1)[0]}", narrow, FlightOptions(), tmp_path,
                     verbose=False)
    with pytest.raises(RunError, match="link budget too small") as e:
        run_flight(req)
    assert "\n" not in str(e.value)


def test_a_slower_echo_is_asked_for_and_its_bytes_go_to_the_state() -> None:
    ten = plan_downlink(5760, 0.6, 50.0, 10.0, 12.0, 0.25, 800.0)
    five = plan_downlink(5760, 0.6, 50.0, 10.0, 12.0, 0.25, 800.0, echo_hz=5.0)
    assert dict(ten.streams_us)[d.MAVLINK_MSG_ID_ATTITUDE_TARGET] == 100_000
    assert dict(five.streams_us)[d.MAVLINK_MSG_ID_ATTITUDE_TARGET] == 200_000
    echo_b = frame_bytes(d.MAVLINK_MSG_ID_ATTITUDE_TARGET)
    per_state = frame_bytes(LPN) + frame_bytes(AQ)
    # 5 echoes of 49 B a second freed: ~2.45 more state pairs of 100 B (rounded to whole us)
    assert five.state_hz - ten.state_hz == pytest.approx(5 * echo_b / per_state, abs=0.05)
    assert five.uplink_bytes_s + five.downlink_bytes_s <= 0.6 * 5760 + 1e-6


def test_echo_hz_must_be_positive() -> None:
    with pytest.raises(ValueError, match="echo_hz"):
        plan_downlink(5760, 0.6, 50.0, 10.0, 12.0, 0.25, echo_hz=0.0)


def test_px4s_rate_budget_leaves_the_planned_streams_unslowed() -> None:
    """PX4 slows every stream by one factor when the frames it budgets exceed MAV_X_RATE, and it
    budgets its onboard STATUSTEXT at 20 Hz x 66 B though no text is queued: with the SiK plan
    that was 0.72 on PX4 SITL (state asked 22.9 Hz, came at 16.5).  The plan asks STATUSTEXT at
    1 Hz; fed to the mock's copy of PX4's budget (PX4's onboard defaults, then the plan's
    SET_MESSAGE_INTERVALs), the state comes at the planned rate."""
    from sitl_mock.config import StreamRates, rates_hz
    from sitl_mock.telemetry import STREAM_BY_ID, Scheduler

    p = plan_downlink(5760, 0.6, 100.0, 10.0, 12.0, 0.25, echo_hz=5.0)
    assert dict(p.streams_us)[d.MAVLINK_MSG_ID_STATUSTEXT] == 1_000_000
    assert {8, 380} <= set(p.streams_off)  # LINK_NODE_STATUS, TIME_ESTIMATE_TO_TARGET
    px4 = Scheduler.from_rates(rates_hz(StreamRates()), 0.0, data_rate_bytes_s=2880.0)
    assert px4.rate_mult < 0.3  # PX4's defaults alone: ~10 kB/s into 2880 B/s
    for msgid, us in ((m, -1) for m in p.streams_off):
        if msgid in STREAM_BY_ID:
            px4.set_interval_us(STREAM_BY_ID[msgid], us, 0.0)
    for msgid, us in p.streams_us:
        px4.set_interval_us(STREAM_BY_ID[msgid], us, 0.0)
    assert px4.rate_mult == 1.0
    assert 1.0 / px4.effective_interval_s("local_position_ned") == pytest.approx(p.state_hz)
    px4.set_interval_us("statustext", 50_000, 0.0)  # PX4's own 20 Hz: the state is slowed
    assert 1.0 / px4.effective_interval_s("local_position_ned") < 0.8 * p.state_hz
