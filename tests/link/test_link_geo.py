"""Geodetic <-> local NED through PROJ: origin, known offsets, round trip < 1 mm in 1 km."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.link.events import GeoPoint
from companion.link.geo import LocalTangentPlane, from_mavlink_int

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL default home


@pytest.fixture(scope="module")
def plane() -> LocalTangentPlane:
    return LocalTangentPlane.at(ZURICH)


def test_origin_maps_to_zero(plane: LocalTangentPlane) -> None:
    assert plane.to_ned(ZURICH.lat_deg, ZURICH.lon_deg, ZURICH.alt_m) == pytest.approx((0, 0, 0), abs=1e-9)


@pytest.mark.parametrize(
    ("dlat", "dlon", "dalt", "expected"),
    [
        (1e-3, 0.0, 0.0, (111.19, 0.0, 0.001)),  # 1 mdeg north ~ 111 m; earth curves away (down)
        (0.0, 1e-3, 0.0, (0.0, 75.49, 0.0)),  # 1 mdeg east ~ 111 m * cos(lat)
        (0.0, 0.0, 10.0, (0.0, 0.0, -10.0)),  # up is negative down
    ],
)
def test_known_offsets(plane: LocalTangentPlane, dlat, dlon, dalt, expected) -> None:
    ned = plane.to_ned(ZURICH.lat_deg + dlat, ZURICH.lon_deg + dlon, ZURICH.alt_m + dalt)
    assert ned == pytest.approx(expected, abs=0.01)


@settings(max_examples=200, deadline=None, database=None)
@given(
    st.floats(-1000, 1000), st.floats(-1000, 1000), st.floats(-1000, 1000),
)
def test_round_trip_within_1km_is_below_1mm(plane: LocalTangentPlane, n, e, down) -> None:
    if math.hypot(n, e, down) > 1000.0:
        return
    lat, lon, alt = plane.to_geodetic((n, e, down))
    back = plane.to_ned(lat, lon, alt)
    assert math.dist(back, (n, e, down)) < 1e-3


def test_mavlink_integer_degrees() -> None:
    assert from_mavlink_int(473977420, -85455940) == pytest.approx((47.397742, -8.545594))
