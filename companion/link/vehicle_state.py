"""What the autopilot's telemetry says about the vehicle, kept apart from the session's protocol
machinery (heartbeats, commands, streams, setpoints): flight mode, armed state, landed state,
home, GPS origin and the local tangent plane that maps FOLLOW_TARGET reports to NED.

Each ``on_*`` takes one decoded message and returns the events its *changes* produce (nothing
for a repeat); a malformed message raises ``ValueError`` for the session to count.  Pure: no
I/O, no clock.
"""

from __future__ import annotations

from typing import Any

from companion.link import events as ev
from companion.link import telemetry as tm
from companion.link.geo import LocalTangentPlane


class VehicleState:
    """The vehicle as its telemetry last described it (None: not heard yet)."""

    def __init__(self) -> None:
        self.mode: str | None = None
        self.armed: bool | None = None
        self.landed_state: int | None = None
        self.home: ev.HomePosition | None = None
        self.gps_origin: ev.GeoPoint | None = None
        self.plane: LocalTangentPlane | None = None

    def on_heartbeat(self, hb: ev.AutopilotHeartbeat) -> list[ev.Event]:
        out: list[ev.Event] = []
        if hb.mode_name != self.mode:
            out.append(ev.ModeChanged(self.mode, hb.mode_name, hb.main_mode, hb.sub_mode))
            self.mode = hb.mode_name
        if hb.armed != self.armed:
            self.armed = hb.armed
            out.append(ev.ArmedChanged(hb.armed))
        return out

    def on_extended_sys_state(self, msg: Any) -> list[ev.Event]:
        state = int(msg.landed_state)
        if state == self.landed_state:
            return []
        self.landed_state = state
        return [tm.landed_state_event(state)]

    def on_gps_origin(self, msg: Any) -> list[ev.Event]:
        origin = tm.geo_point(msg)
        if origin == self.gps_origin:
            return []
        self.gps_origin = origin
        self.plane = LocalTangentPlane.at(origin)
        return [ev.GpsOrigin(origin)]

    def on_home(self, msg: Any) -> list[ev.Event]:
        home = tm.home_event(msg)
        origin = tm.origin_from_home(home) if self.gps_origin is None else None
        if home == self.home:
            return []
        self.home = home
        if origin is not None:  # no GPS_GLOBAL_ORIGIN yet: home defines the local frame
            self.plane = LocalTangentPlane.at(origin)
        return [home]
