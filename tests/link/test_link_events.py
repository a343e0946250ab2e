"""Events reject non-finite and absurd values at construction."""

from __future__ import annotations

import math

import pytest

from companion.link import events as ev

nan, inf = math.nan, math.inf


def test_valid_local_position_keeps_values_as_float_tuples() -> None:
    lp = ev.LocalPosition(10, (1, 2, 3), (0, 0, 0))
    assert lp.p_ned_m == (1.0, 2.0, 3.0) and isinstance(lp.p_ned_m[0], float)


@pytest.mark.parametrize(
    "make",
    [
        lambda: ev.LocalPosition(1, (nan, 0, 0), (0, 0, 0)),
        lambda: ev.LocalPosition(1, (0, 0, 0), (0, inf, 0)),
        lambda: ev.LocalPosition(1, (1e9, 0, 0), (0, 0, 0)),
        lambda: ev.LocalPosition(1, (0, 0), (0, 0, 0)),
        lambda: ev.LocalPosition(-1, (0, 0, 0), (0, 0, 0)),
        lambda: ev.AttitudeQuaternion(1, (0, 0, 0, 0), (0, 0, 0)),
        lambda: ev.AttitudeQuaternion(1, (1.5, 0, 0, 0), (0, 0, 0)),
        lambda: ev.AttitudeQuaternion(1, (1, 0, 0, 0), (nan, 0, 0)),
        lambda: ev.TargetReport(2, "FOLLOW_TARGET", 0.0, "sender", 0.0),
        lambda: ev.TargetReport(2, "FOLLOW_TARGET", 0.0, "sender", 0.0, lat_deg=91, lon_deg=0, alt_m=0),
        lambda: ev.TargetReport(2, "FOLLOW_TARGET", 0.0, "sender", 0.0, lat_deg=1, lon_deg=0),
        lambda: ev.TargetReport(2, "FOLLOW_TARGET", nan, "sender", 0.0, p_ned_m=(0, 0, 0)),
        lambda: ev.TargetReport(2, "FOLLOW_TARGET", 0.0, "guess", 0.0, p_ned_m=(0, 0, 0)),
        lambda: ev.GeoPoint(0, 0, 1e9),
    ],
)
def test_bad_values_are_rejected(make) -> None:
    with pytest.raises(ValueError):
        make()


def test_quaternion_is_renormalised() -> None:
    q = ev.AttitudeQuaternion(1, (1.05, 0, 0, 0), (0, 0, 0)).q_wxyz
    assert q == (1.0, 0.0, 0.0, 0.0)


def test_events_are_frozen() -> None:
    lp = ev.LocalPosition(1, (0, 0, 0), (0, 0, 0))
    with pytest.raises(AttributeError):
        lp.time_boot_ms = 2  # type: ignore[misc]
