"""Geodetic <-> local NED about an origin (GPS_GLOBAL_ORIGIN or HOME_POSITION), via PROJ.

Why pyproj: PROJ's ``cart`` + ``topocentric`` pipeline is the exact WGS-84
geodetic -> ECEF -> local ENU transformation (no flat-earth approximation), maintained by
the geodesy community; we only swap ENU to NED. Heights are taken as given: MAVLink's
FOLLOW_TARGET and GPS_GLOBAL_ORIGIN altitudes are both AMSL, and the geoid undulation is
constant to millimetres over the few kilometres a flight spans, so it cancels in the
difference.
"""

from __future__ import annotations

from dataclasses import dataclass

from pyproj import Transformer
from pyproj.enums import TransformDirection

from companion.link.events import GeoPoint

DEG_E7 = 1e-7  # MAVLink lat/lon unit (deg)


@dataclass(frozen=True, slots=True)
class LocalTangentPlane:
    """NED frame tangent to WGS-84 at ``origin``. Build with :meth:`at`."""

    origin: GeoPoint
    _transformer: Transformer

    @classmethod
    def at(cls, origin: GeoPoint) -> LocalTangentPlane:
        """Create the plane (PROJ loads its pipeline here, once per origin)."""
        pipeline = (
            "+proj=pipeline +step +proj=cart +ellps=WGS84 "
            f"+step +proj=topocentric +ellps=WGS84 +lat_0={origin.lat_deg!r} "
            f"+lon_0={origin.lon_deg!r} +h_0={origin.alt_m!r}"
        )
        return cls(origin, Transformer.from_pipeline(pipeline))

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Geodetic point (deg, deg, m) -> NED offset from the origin (m)."""
        e, n, u = self._transformer.transform(
            lon_deg, lat_deg, alt_m, direction=TransformDirection.FORWARD
        )
        return float(n), float(e), -float(u)

    def to_geodetic(self, p_ned_m: tuple[float, float, float]) -> tuple[float, float, float]:
        """NED offset (m) -> geodetic ``(lat_deg, lon_deg, alt_m)``."""
        n, e, d = p_ned_m
        lon, lat, alt = self._transformer.transform(
            e, n, -d, direction=TransformDirection.INVERSE
        )
        return float(lat), float(lon), float(alt)


def from_mavlink_int(lat_e7: int, lon_e7: int) -> tuple[float, float]:
    """MAVLink int32 lat/lon (1e-7 deg) -> degrees."""
    return lat_e7 * DEG_E7, lon_e7 * DEG_E7
