"""PX4 custom_mode layout and DO_SET_MODE parameters."""

from __future__ import annotations

import pytest

from companion.link import px4


@pytest.mark.parametrize(
    ("main", "sub", "name"),
    [(6, 0, "OFFBOARD"), (4, 2, "AUTO.TAKEOFF"), (4, 3, "AUTO.LOITER"), (4, 5, "AUTO.RTL"),
     (4, 6, "AUTO.LAND"), (3, 0, "POSCTL"), (99, 1, "MODE(99,1)")],
)
def test_custom_mode_round_trip_and_names(main: int, sub: int, name: str) -> None:
    custom = px4.encode_custom_mode(main, sub)
    assert custom == (main << 16) | (sub << 24)
    assert px4.decode_custom_mode(custom) == (main, sub)
    assert px4.mode_name(main, sub) == name


def test_do_set_mode_params_are_unshifted() -> None:
    assert px4.do_set_mode_params(px4.MAIN_OFFBOARD) == (1.0, 6.0, 0.0)
    assert px4.do_set_mode_params(px4.MAIN_AUTO, px4.SUB_AUTO_LAND) == (1.0, 4.0, 6.0)
