"""PX4's azimuthal equidistant projection about home, and its inverse."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_mock.geo import EARTH_RADIUS_M, lla_to_ned, ned_to_lla

HOME = (47.397742, 8.545594, 488.0)


def test_origin_maps_to_home() -> None:
    assert ned_to_lla(0.0, 0.0, 0.0, *HOME) == HOME


@settings(max_examples=200, deadline=None)
@given(st.floats(-500, 500), st.floats(-500, 500), st.floats(-100, 100))
def test_round_trip(n: float, e: float, d: float) -> None:
    lat, lon, alt = ned_to_lla(n, e, d, *HOME)
    assert lla_to_ned(lat, lon, alt, *HOME) == pytest.approx((n, e, d), abs=1e-6)


def test_one_metre_north_is_one_arc_metre() -> None:
    import math
    lat, lon, alt = ned_to_lla(1.0, 0.0, -2.0, *HOME)
    assert math.radians(lat - HOME[0]) * EARTH_RADIUS_M == pytest.approx(1.0, rel=1e-9)
    assert lon == pytest.approx(HOME[1]) and alt == 490.0


def test_matches_pyproj_aeqd_on_the_same_sphere() -> None:
    pyproj = pytest.importorskip("pyproj")
    proj = pyproj.Proj(proj="aeqd", lat_0=HOME[0], lon_0=HOME[1], R=EARTH_RADIUS_M)
    lat, lon, _ = ned_to_lla(3.0, -4.0, 0.0, *HOME)
    east, north = proj(lon, lat)
    assert (north, east) == pytest.approx((3.0, -4.0), abs=1e-6)
