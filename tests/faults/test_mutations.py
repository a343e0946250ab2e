"""The datagram generator itself: seeded, every kind present, and harmless by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_mock.autopilot import GCS, ONBOARD, Autopilot
from sitl_mock.codec import Decoder
from sitl_mock.config import default_config
from sitl_mock.modes import Mode

from .mutations import KINDS, companion_seeds, flood

pytestmark = pytest.mark.faults


def test_same_seed_same_datagrams() -> None:
    a = flood(np.random.default_rng(3), 500)
    b = flood(np.random.default_rng(3), 500)
    assert a == b
    assert a != flood(np.random.default_rng(4), 500)


def test_kinds_are_cycled_so_every_kind_is_sent() -> None:
    kinds = [d.kind for d in flood(np.random.default_rng(0), 10 * len(KINDS))]
    assert {k: kinds.count(k) for k in KINDS} == {k: 10 for k in KINDS}


@pytest.mark.parametrize("kind, counter", [
    ("bad_crc", "bad_crc"), ("mavlink1", "mavlink1"), ("unknown_id", "unknown_id"),
    ("truncated", "truncated"), ("bitflip", None)])
def test_each_kind_is_classified_as_bad_by_the_mock_codec(kind: str, counter: str | None) -> None:
    d = Decoder()
    for dg in flood(np.random.default_rng(1), 300, kinds=[kind]):
        assert d.decode_datagram(dg.data) == [], kind
    c = d.counters.as_dict()
    assert c["ok"] == 0
    if counter is not None:
        assert c[counter] >= 300 * 0.9, c


@pytest.mark.parametrize("kind", ["absurd", "other_system"])
def test_absurd_and_other_system_frames_are_valid_mavlink(kind: str) -> None:
    d = Decoder()
    msgs = [m for dg in flood(np.random.default_rng(2), 300, kinds=[kind])
            for m in d.decode_datagram(dg.data)]
    assert len(msgs) == 300 and d.counters.ok == 300


def test_twenty_thousand_datagrams_never_arm_move_or_switch_the_autopilot() -> None:
    ap = Autopilot(default_config())
    for i, dg in enumerate(flood(np.random.default_rng(5), 20_000)):
        ap.receive(ONBOARD if i % 2 else GCS, dg.data)
        if i % 100 == 0:
            ap.advance(ap.t_s + 0.01)
            ap.data_to_send()
    c = ap.counters()
    assert not ap.armed and ap.mode == Mode.HOLD
    assert all(math.isfinite(x) for x in ap.vehicle.plant.p_ned_m)
    assert ap.vehicle.plant.p_ned_m[2] == 0.0
    assert [e for e in ap.events if "error" in e] == []
    assert c["invalid"] > 0 and c["other_target"] > 0 and c["mavlink1"] > 0


def test_companion_seeds_make_telemetry_floods() -> None:
    d = Decoder()
    kinds = {m.get_type() for dg in flood(np.random.default_rng(6), 400, companion_seeds(),
                                          kinds=["absurd", "oversized", "truncated"])
             for m in d.decode_datagram(dg.data)}
    assert "LOCAL_POSITION_NED" in kinds and "ATTITUDE_QUATERNION" in kinds
