"""Local tangent plane <-> WGS-84 latitude/longitude, as PX4's ``lib/geo`` map projection does.

PX4 converts between its local NED frame and lat/lon with an azimuthal equidistant projection
about the EKF origin on a sphere of radius ``CONSTANTS_RADIUS_OF_EARTH = 6371000 m``
(``MapProjection::project`` / ``reproject``).  The mock uses the very same formulas, so a client
that converts the mock's GLOBAL_POSITION_INT or the target's FOLLOW_TARGET back with PX4's formulas
(or with pyproj's ``+proj=aeqd`` on that sphere) recovers the NED position to well below a
millimetre over the few metres of a flight.  Altitude: ``alt_amsl_m = home_alt_amsl_m - z_ned_m``.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0  # PX4 CONSTANTS_RADIUS_OF_EARTH


def ned_to_lla(
    north_m: float, east_m: float, down_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float,
) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_amsl_m) of a NED point about the origin (PX4 ``reproject``)."""
    x_rad = north_m / EARTH_RADIUS_M
    y_rad = east_m / EARTH_RADIUS_M
    c = math.hypot(x_rad, y_rad)
    lat0 = math.radians(lat0_deg)
    lon0 = math.radians(lon0_deg)
    if c == 0.0:
        return lat0_deg, lon0_deg, alt0_m - down_m
    sin_c, cos_c = math.sin(c), math.cos(c)
    sin_lat0, cos_lat0 = math.sin(lat0), math.cos(lat0)
    lat = math.asin(cos_c * sin_lat0 + (x_rad * sin_c * cos_lat0) / c)
    lon = lon0 + math.atan2(y_rad * sin_c, c * cos_lat0 * cos_c - x_rad * sin_lat0 * sin_c)
    return math.degrees(lat), math.degrees(lon), alt0_m - down_m


def lla_to_ned(
    lat_deg: float, lon_deg: float, alt_amsl_m: float, lat0_deg: float, lon0_deg: float,
    alt0_m: float,
) -> tuple[float, float, float]:
    """NED (m) of a lat/lon/alt about the origin (PX4 ``project``)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    cos_d_lon = math.cos(lon - lon0)
    arg = math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_d_lon
    arg = max(-1.0, min(1.0, arg))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
    north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_d_lon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east, alt0_m - alt_amsl_m
