"""The moving target: reference (40), position-only FOLLOW_TARGET reports, noise and dropouts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Decoder
from sitl_mock.config import default_config
from sitl_mock.geo import lla_to_ned
from sitl_mock.target import TargetSystem, reference_ned_m

CFG = default_config()
HOME = (CFG.home.lat_deg, CFG.home.lon_deg, CFG.home.alt_amsl_m)


def decode(datagrams: list[bytes]) -> list:
    d = Decoder()
    return [m for b in datagrams for m in d.decode_datagram(b)]


def target(**changes) -> TargetSystem:
    return TargetSystem(dataclasses.replace(CFG.target, **changes), CFG.home,
                        np.random.default_rng(3))


def test_reference_40_at_zero() -> None:
    assert reference_ned_m(0.0) == (0.0, 1.0, -2.0)


@pytest.mark.parametrize("t", [0.3, 1.0, math.pi / 2, 10.0])
def test_reference_40(t: float) -> None:
    n, e, d = reference_ned_m(t)
    assert (n, e, -d) == pytest.approx((math.sin(t), math.cos(t), 2 + 0.5 * math.sin(t)))


def test_reports_at_rate_and_one_heartbeat_per_second() -> None:
    msgs = decode(target().advance(1.999))
    kinds = [m.get_type() for m in msgs]
    assert kinds.count("HEARTBEAT") == 2 and kinds.count("FOLLOW_TARGET") == 40


def test_heartbeat_is_not_an_autopilot() -> None:
    hb = decode(target().advance(0.0))[0]
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID and hb.get_srcSystem() == 2
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER


def test_follow_target_carries_only_position_following_40() -> None:
    for m in decode(target().advance(3.0)):
        if m.get_type() != "FOLLOW_TARGET":
            continue
        assert m.est_capabilities == 1
        assert list(m.vel) == [0, 0, 0] and list(m.acc) == [0, 0, 0]
        n, e, d = lla_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt, *HOME)
        rn, re_, rd = reference_ned_m(m.timestamp / 1000.0)
        assert abs(n - rn) < 0.01 and abs(e - re_) < 0.01 and abs(d - rd) < 1e-4


def test_noise_is_seeded_gaussian() -> None:
    errs = []
    for m in decode(target(noise_m=0.5, rate_hz=100.0).advance(20.0)):
        if m.get_type() == "FOLLOW_TARGET":
            n, _, _ = lla_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt, *HOME)
            errs.append(n - reference_ned_m(m.timestamp / 1000.0)[0])
    assert np.std(errs) == pytest.approx(0.5, rel=0.1) and abs(np.mean(errs)) < 0.05
    assert target(noise_m=0.5).advance(1.0) == target(noise_m=0.5).advance(1.0)


def test_dropouts_skip_reports() -> None:
    t = target(dropout_prob=0.5)
    msgs = decode(t.advance(10.0))
    n = sum(1 for m in msgs if m.get_type() == "FOLLOW_TARGET")
    assert 60 < n < 140 and t.reports_dropped == 201 - n


def test_local_position_ned_variant() -> None:
    msgs = [m for m in decode(target(message="local_position_ned").advance(1.0))
            if m.get_type() == "LOCAL_POSITION_NED"]
    m = msgs[-1]
    assert (m.x, m.y, m.z) == pytest.approx(reference_ned_m(m.time_boot_ms / 1000.0), abs=1e-5)


def test_disabled_target_sends_nothing() -> None:
    assert target(enabled=False).advance(5.0) == []
