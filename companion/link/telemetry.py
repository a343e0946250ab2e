"""Autopilot telemetry -> events: pure translation plus the per-stream sample clock.

Why separate from the session: turning a pymavlink message into a validated event is
a pure function (no state, easy to table-test), and deciding whether a sample is new,
a duplicate, out of order, or the sign of a reboot is a small state machine of its
own. The session composes both.

Every ``*_event`` function raises ``ValueError`` on NaN/inf/absurd values (via the
event constructors); the caller counts and drops.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from companion.link import events as ev
from companion.link import px4
from companion.link.codec import dialect
from companion.link.geo import DEG_E7, LocalTangentPlane

MM = 1e-3  # m per mm (MAVLink altitudes in GPS_GLOBAL_ORIGIN / HOME_POSITION)


def heartbeat_event(msg: Any, sysid: int, compid: int) -> ev.AutopilotHeartbeat:
    """HEARTBEAT -> AutopilotHeartbeat with PX4 custom_mode decoded."""
    custom_mode, base_mode = int(msg.custom_mode), int(msg.base_mode)
    main, sub = px4.decode_custom_mode(custom_mode)
    return ev.AutopilotHeartbeat(
        sysid, compid, int(msg.type), int(msg.autopilot), base_mode, custom_mode,
        int(msg.system_status), bool(base_mode & px4.MAV_MODE_FLAG_SAFETY_ARMED),
        main, sub, px4.mode_name(main, sub),
    )


def local_position_event(msg: Any) -> ev.LocalPosition:
    """LOCAL_POSITION_NED -> LocalPosition (m, m/s, NED)."""
    return ev.LocalPosition(
        int(msg.time_boot_ms), (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
    )


def attitude_event(msg: Any) -> ev.AttitudeQuaternion:
    """ATTITUDE_QUATERNION (q1 = w) -> AttitudeQuaternion (q_wxyz, FRD rad/s)."""
    return ev.AttitudeQuaternion(
        int(msg.time_boot_ms),
        (msg.q1, msg.q2, msg.q3, msg.q4),
        (msg.rollspeed, msg.pitchspeed, msg.yawspeed),
    )


def geo_point(msg: Any) -> ev.GeoPoint:
    """GPS_GLOBAL_ORIGIN or HOME_POSITION latitude/longitude (1e-7 deg), altitude (mm)."""
    return ev.GeoPoint(msg.latitude * DEG_E7, msg.longitude * DEG_E7, msg.altitude * MM)


def home_event(msg: Any) -> ev.HomePosition:
    """HOME_POSITION -> HomePosition (geodetic and local NED)."""
    return ev.HomePosition(geo_point(msg), (msg.x, msg.y, msg.z))


def origin_from_home(home: ev.HomePosition) -> ev.GeoPoint:
    """The local-frame origin implied by home: home minus home's local offset."""
    n, e, d = home.p_ned_m
    lat, lon, alt = LocalTangentPlane.at(home.origin).to_geodetic((-n, -e, -d))
    return ev.GeoPoint(lat, lon, alt)


def landed_state_event(state: int) -> ev.LandedState:
    entry = dialect.enums["MAV_LANDED_STATE"].get(state)
    return ev.LandedState(state, entry.name if entry is not None else f"MAV_LANDED_STATE_{state}")


def follow_target_report(
    msg: Any, sysid: int, now_s: float, plane: LocalTangentPlane | None
) -> ev.TargetReport:
    """FOLLOW_TARGET -> TargetReport; local NED only if the vehicle's origin is known.

    ``timestamp`` (ms since the sender's boot) is used when non-zero, else ``now_s``.
    """
    lat, lon, alt = msg.lat * DEG_E7, msg.lon * DEG_E7, float(msg.alt)
    geo = ev.GeoPoint(lat, lon, alt)  # validates before PROJ sees the point
    p_ned = plane.to_ned(geo.lat_deg, geo.lon_deg, geo.alt_m) if plane is not None else None
    stamp_ms = int(msg.timestamp)
    return ev.TargetReport(
        sysid, "FOLLOW_TARGET",
        stamp_ms / 1000.0 if stamp_ms else now_s, "sender" if stamp_ms else "receive",
        now_s, p_ned, lat, lon, alt,
    )


def local_target_report(msg: Any, sysid: int, now_s: float) -> ev.TargetReport:
    """LOCAL_POSITION_NED of the target system -> TargetReport (same local frame assumed)."""
    return ev.TargetReport(
        sysid, "LOCAL_POSITION_NED", int(msg.time_boot_ms) / 1000.0, "sender", now_s,
        (msg.x, msg.y, msg.z),
    )


@dataclass(slots=True)
class SampleClock:
    """Per-stream ordering of sender timestamps, and reboot detection.

    A sample is new only if its time is strictly later than the last accepted one of
    its stream (UDP may duplicate and reorder). A jump back of the autopilot's
    time_boot_ms by more than ``reboot_threshold_ms`` below the newest ever seen is a
    reboot: the streams start over.
    """

    reboot_threshold_ms: int
    last_ms: dict[str, int] = field(default_factory=dict)
    latest_boot_ms: int | None = None

    def order(self, key: str, time_ms: int) -> str | None:
        """None if the sample is new (and remember it), else the rejection kind."""
        last = self.last_ms.get(key)
        if last is not None and time_ms <= last:
            return "duplicate_time" if time_ms == last else "time_backwards"
        self.last_ms[key] = time_ms
        return None

    def observe_boot(self, time_boot_ms: int) -> int | None:
        """Track the autopilot's clock; return the previous newest time on a reboot."""
        latest = self.latest_boot_ms
        if latest is not None and time_boot_ms < latest - self.reboot_threshold_ms:
            self.latest_boot_ms = time_boot_ms
            for key in [k for k in self.last_ms if not k.startswith("target")]:
                del self.last_ms[key]
            return latest
        if latest is None or time_boot_ms > latest:
            self.latest_boot_ms = time_boot_ms
        return None
