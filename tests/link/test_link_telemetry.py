"""SampleClock ordering and reboot detection; pure message -> event translation."""

from __future__ import annotations

import pytest

from companion.link import telemetry as tm
from companion.link.codec import dialect as d
from companion.link.events import GeoPoint, HomePosition


def test_first_sample_is_new() -> None:
    assert tm.SampleClock(3000).order("lp", 0) is None


@pytest.mark.parametrize(("t", "kind"), [(1001, None), (1000, "duplicate_time"), (999, "time_backwards")])
def test_ordering(t: int, kind: str | None) -> None:
    clock = tm.SampleClock(3000)
    clock.order("lp", 1000)
    assert clock.order("lp", t) == kind


def test_reboot_is_a_jump_back_beyond_the_threshold() -> None:
    clock = tm.SampleClock(3000)
    assert clock.observe_boot(10_000) is None
    assert clock.observe_boot(7_500) is None  # reordering, not a reboot
    clock.order("lp", 10_000)
    assert clock.observe_boot(100) == 10_000
    assert clock.order("lp", 100) is None  # streams start over


def test_heartbeat_translation_decodes_mode_and_armed() -> None:
    msg = d.MAVLink_heartbeat_message(2, 12, 129, (4 << 16) | (5 << 24), 4, 3)
    hb = tm.heartbeat_event(msg, 1, 1)
    assert (hb.mode_name, hb.armed, hb.main_mode, hb.sub_mode) == ("AUTO.RTL", True, 4, 5)


def test_origin_from_home_removes_home_offset() -> None:
    home = HomePosition(GeoPoint(47.0, 8.0, 500.0), (100.0, 0.0, -2.0))
    origin = tm.origin_from_home(home)
    assert origin.lat_deg < 47.0 and origin.alt_m == pytest.approx(498.0, abs=0.01)
