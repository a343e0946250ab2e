"""PX4's MAV_X_RATE on the mock's onboard link: streams slowed together to fit, HEARTBEAT not.

PX4 (Mavlink::update_rate_mult) scales every stream but the constant-rate ones by one factor
when their nominal bytes per second exceed the link's data rate; on a serial radio with
MAV_X_RATE 0 that rate is baudrate / 20.  Without it the mock's default onboard streams
(~10 kB/s) fill a 57 600 baud radio before a companion's SET_MESSAGE_INTERVAL gets through.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot
from sitl_mock.config import ConfigError, load_config
from sitl_mock.telemetry import STREAM_FRAME_BYTES, Scheduler

from .helpers import Client, quiet_config

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def limited(rate_bytes_s: float) -> tuple[Autopilot, Client]:
    cfg = quiet_config()
    cfg = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, onboard_data_rate_bytes_s=rate_bytes_s))
    ap = Autopilot(cfg)
    return ap, Client(ap)


def nominal_bytes(msgs: list) -> int:
    """As PX4 budgets them: full payloads (MAVLink 2 truncates trailing zeros on the wire)."""
    return sum(STREAM_FRAME_BYTES[m.get_type().lower()] for m in msgs)


def test_frame_sizes_are_mavlink2_full_payloads() -> None:
    assert STREAM_FRAME_BYTES["local_position_ned"] == 12 + 28
    assert STREAM_FRAME_BYTES["attitude_quaternion"] == 12 + 48
    assert STREAM_FRAME_BYTES["heartbeat"] == 12 + 9


def test_streams_fit_the_data_rate_and_heartbeat_keeps_its_rate() -> None:
    _ap, cl = limited(2880.0)
    cl.run(3.5)
    sent = nominal_bytes(cl.inbox) / 3.5
    assert 0.9 * 2880 <= sent <= 1.02 * 2880, sent
    assert sum(1 for m in cl.inbox if m.get_type() == "HEARTBEAT") == 4  # t = 0, 1, 2, 3
    # slowed together: the ratio of two streams stays that of their own rates (100 : 50 Hz)
    att = sum(1 for m in cl.inbox if m.get_type() == "ATTITUDE")
    quat = sum(1 for m in cl.inbox if m.get_type() == "ATTITUDE_QUATERNION")
    assert att == pytest.approx(2 * quat, rel=0.1)


def test_switching_streams_off_gives_the_rest_their_own_rates_back() -> None:
    _ap, cl = limited(2880.0)
    keep = {mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
            mavlink.MAVLINK_MSG_ID_HEARTBEAT}
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "HIGHRES_IMU", "SYS_STATUS",
                 "EXTENDED_SYS_STATE", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "ATTITUDE_TARGET",
                 "STATUSTEXT"):
        msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
        assert msg_id not in keep
        assert cl.ack(511, msg_id, -1) == ACCEPTED
    assert cl.ack(511, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000) == ACCEPTED  # 20 Hz
    assert cl.ack(511, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 50_000) == ACCEPTED
    cl.inbox.clear()
    cl.run(2.0)
    for kind in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):  # 2 x 20 Hz x ~50 B: fits
        assert abs(sum(1 for m in cl.inbox if m.get_type() == kind) - 40) <= 1


def test_the_multiplier_never_drops_below_five_percent() -> None:
    s = Scheduler.from_rates({"heartbeat": 1.0, "attitude": 100.0}, 0.0, data_rate_bytes_s=10.0)
    assert s.rate_mult == 0.05
    assert s.effective_interval_s("attitude") == pytest.approx(0.2)
    assert s.effective_interval_s("heartbeat") == 1.0


def test_no_limit_by_default() -> None:
    _ap, cl = limited(0.0)
    cl.run(1.0)
    assert abs(sum(1 for m in cl.inbox if m.get_type() == "ATTITUDE") - 100) <= 1


def test_a_negative_data_rate_is_refused(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    mock_toml = Path(__file__).resolve().parents[2] / "configs" / "mock.toml"
    bad.write_text(f'extends = "{mock_toml}"\n[link]\nonboard_data_rate_bytes_s = -1.0\n')
    with pytest.raises(ConfigError, match="onboard_data_rate_bytes_s"):
        load_config(bad)


def test_statustext_counts_in_the_budget_though_no_text_is_sent() -> None:
    """PX4 SITL at MAV_X_RATE 2880 with the SiK downlink plan of 2026-12-22 (state 22.9 Hz, echo
    5 Hz) and its onboard STATUSTEXT at 20 Hz: "tx rate mult: 0.720", the state came at 16.5 Hz
    (`mavlink status`; PX4 also counted LINK_NODE_STATUS and TIME_ESTIMATE_TO_TARGET, 80 B/s,
    that the mock does not have).  Asked at 1 Hz, as the plan now does, nothing is slowed."""
    plan = {"heartbeat": 1.0, "local_position_ned": 22.9, "attitude_quaternion": 22.9,
            "attitude_target": 5.0, "extended_sys_state": 1.0, "home_position": 0.2,
            "gps_global_origin": 0.2}
    s = Scheduler.from_rates({**plan, "statustext": 20.0}, 0.0, data_rate_bytes_s=2880.0)
    assert STREAM_FRAME_BYTES["statustext"] == 12 + 54
    assert s.rate_mult == pytest.approx(0.735, abs=0.002)
    assert 1.0 / s.effective_interval_s("local_position_ned") == pytest.approx(16.8, abs=0.1)
    assert Scheduler.from_rates({**plan, "statustext": 1.0}, 0.0,
                                data_rate_bytes_s=2880.0).rate_mult == 1.0


def test_the_mock_sends_no_statustext_and_refuses_to_request_one() -> None:
    _ap, cl = limited(0.0)
    cl.run(1.0)
    assert not any(m.get_type() == "STATUSTEXT" for m in cl.inbox)
    assert cl.ack(512, mavlink.MAVLINK_MSG_ID_STATUSTEXT) == mavlink.MAV_RESULT_UNSUPPORTED
