"""`companion demo --link NAME` without --config flies the radio's Case 2 flight, and the target
reports in the 40 B message on a narrow radio (issue 13: the judged command names no config)."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.config import ConfigError, load_config
from companion.demo_cli import NARROW_LINK_BYTES_S, demo_flight_for_link, link_flight_choice

ROOT = Path(__file__).resolve().parents[1]


def test_no_link_keeps_the_plain_demo() -> None:
    assert demo_flight_for_link(None, None, "auto") == (None, "follow_target")
    assert demo_flight_for_link(None, None, "local_position_ned") == (None, "local_position_ned")


def test_a_sik_radio_gets_the_sik_config_and_the_small_target_message() -> None:
    cfg, msg = demo_flight_for_link("sik57600", None, "auto")
    assert msg == "local_position_ned"
    assert cfg is not None and Path(cfg.source).name == "mock_case2_sik.toml"
    assert cfg.vehicle.rate_command_filter_hz > 0  # on top of the radio config
    assert cfg.link.capacity_bytes_s == 5760.0 < NARROW_LINK_BYTES_S
    assert cfg.link.other_downlink_bytes_s == 20 * 40.0  # 20 Hz x 40 B on the same radio
    assert cfg.predictor.link_delay == "uplink" and cfg.predictor.bridge_hz > 0


def test_a_wide_link_keeps_follow_target_and_an_explicit_choice_wins() -> None:
    wide, msg = demo_flight_for_link("wifi", None, "auto")
    assert msg == "follow_target"
    assert wide is not None and Path(wide.source).name == "mock_case2_radio.toml"
    cfg, msg = demo_flight_for_link("sik57600", None, "follow_target")
    assert msg == "follow_target" and cfg is not None
    assert cfg.link.other_downlink_bytes_s == 20 * 105.0


def test_an_explicit_config_is_flown_as_given() -> None:
    own = load_config(ROOT / "configs" / "mock_case2.toml")
    cfg, _ = demo_flight_for_link("sik57600", own, "auto")
    assert cfg is not None and Path(cfg.source).name == "mock_case2.toml"


def test_a_bad_profile_is_one_config_error() -> None:
    with pytest.raises(ConfigError, match="nope"):
        demo_flight_for_link("nope", None, "auto")


def test_the_choice_alone_names_the_shipped_config_and_message() -> None:
    """What benchmarks/compare.py --link flies without --config (the demo's own choice)."""
    assert link_flight_choice("sik57600") == ("mock_case2_sik", "local_position_ned")
    assert link_flight_choice("sik57600_lossy") == ("mock_case2_sik", "local_position_ned")
    assert link_flight_choice("wifi") == ("mock_case2_radio", "follow_target")
    with pytest.raises(ConfigError, match="nope"):
        link_flight_choice("nope")
