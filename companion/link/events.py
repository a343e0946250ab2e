"""Frozen, validated events the session hands to the app.

Why validation lives here: an event that exists is a sample the controller may use.
Each constructor rejects NaN/inf and physically absurd values with ``ValueError``; the
session catches it, counts the rejection by kind and emits nothing, so a corrupted or
hostile frame can never reach the controller as a valid sample.

Vectors are tuples of floats (immutable); ``np.asarray`` them where needed.
Frames: NED position/velocity about the autopilot's local origin, FRD body rates,
quaternions in MAVLink order ``q_wxyz`` (body FRD -> NED).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

MAX_POSITION_M = 1.0e5  # |p| component bound: beyond it a local position is absurd
MAX_SPEED_M_S = 1.0e3  # velocity component bound
MAX_RATE_RAD_S = 100.0  # body rate bound
QUATERNION_NORM_TOLERANCE = 0.1  # |‖q‖ - 1| above this: corrupt, not merely rounded
MAX_ALT_M = 1.0e5  # AMSL altitude bound
MIN_ALT_M = -1.0e3

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _vector(name: str, values: Sequence[float], size: int, bound: float) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if len(out) != size:
        raise ValueError(f"{name}: expected {size} components, got {len(out)}")
    for v in out:
        if not math.isfinite(v):
            raise ValueError(f"{name}: non-finite component")
        if abs(v) > bound:
            raise ValueError(f"{name}: component {v:g} beyond {bound:g}")
    return out


def _finite(name: str, value: float, lo: float, hi: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: non-finite")
    if not lo <= v <= hi:
        raise ValueError(f"{name}: {v:g} outside [{lo:g}, {hi:g}]")
    return v


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True, slots=True)
class AutopilotConnected:
    """First heartbeat heard from the configured autopilot (or heard again after loss)."""

    sysid: int
    compid: int


@dataclass(frozen=True, slots=True)
class AutopilotLost:
    """No heartbeat from the autopilot for ``silence_s`` seconds."""

    silence_s: float


@dataclass(frozen=True, slots=True)
class AutopilotHeartbeat:
    """A HEARTBEAT of the autopilot, PX4 custom_mode decoded."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    armed: bool
    main_mode: int
    sub_mode: int
    mode_name: str


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED: position (m) and velocity (m/s) in the local NED frame."""

    time_boot_ms: int
    p_ned_m: Vec3
    v_ned_m_s: Vec3

    def __post_init__(self) -> None:
        if self.time_boot_ms < 0:
            raise ValueError("time_boot_ms negative")
        _set(self, "p_ned_m", _vector("p_ned_m", self.p_ned_m, 3, MAX_POSITION_M))
        _set(self, "v_ned_m_s", _vector("v_ned_m_s", self.v_ned_m_s, 3, MAX_SPEED_M_S))


@dataclass(frozen=True, slots=True)
class AttitudeQuaternion:
    """ATTITUDE_QUATERNION: unit ``q_wxyz`` (FRD -> NED, renormalised) and FRD rates (rad/s)."""

    time_boot_ms: int
    q_wxyz: Quat
    omega_frd_rad_s: Vec3

    def __post_init__(self) -> None:
        if self.time_boot_ms < 0:
            raise ValueError("time_boot_ms negative")
        q = _vector("q_wxyz", self.q_wxyz, 4, 2.0)
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise ValueError(f"q_wxyz: norm {norm:g} is not near 1")
        _set(self, "q_wxyz", tuple(c / norm for c in q))
        _set(
            self,
            "omega_frd_rad_s",
            _vector("omega_frd_rad_s", self.omega_frd_rad_s, 3, MAX_RATE_RAD_S),
        )


@dataclass(frozen=True, slots=True)
class TargetReport:
    """A position report of the tracked target (FOLLOW_TARGET or LOCAL_POSITION_NED).

    ``time_s`` is the sender's timestamp when it has one (``time_source == "sender"``,
    seconds since the sender's boot) or else the driver's receive time
    (``"receive"``). ``p_ned_m`` is in the *vehicle's* local NED frame; it is None for a
    FOLLOW_TARGET received before the vehicle's origin was known (lat/lon/alt are kept).
    """

    sysid: int
    source: str  # "FOLLOW_TARGET" or "LOCAL_POSITION_NED"
    time_s: float
    time_source: str  # "sender" or "receive"
    receive_time_s: float
    p_ned_m: Vec3 | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None  # AMSL

    def __post_init__(self) -> None:
        _finite("time_s", self.time_s, -1e12, 1e12)
        _finite("receive_time_s", self.receive_time_s, -1e12, 1e12)
        if self.time_source not in ("sender", "receive"):
            raise ValueError(f"time_source {self.time_source!r}")
        if self.p_ned_m is not None:
            _set(self, "p_ned_m", _vector("p_ned_m", self.p_ned_m, 3, MAX_POSITION_M))
        geo = (self.lat_deg, self.lon_deg, self.alt_m)
        if any(v is not None for v in geo):
            if any(v is None for v in geo):
                raise ValueError("lat_deg, lon_deg, alt_m: all or none")
            _set(self, "lat_deg", _finite("lat_deg", self.lat_deg, -90.0, 90.0))  # type: ignore[arg-type]
            _set(self, "lon_deg", _finite("lon_deg", self.lon_deg, -180.0, 180.0))  # type: ignore[arg-type]
            _set(self, "alt_m", _finite("alt_m", self.alt_m, MIN_ALT_M, MAX_ALT_M))  # type: ignore[arg-type]
        elif self.p_ned_m is None:
            raise ValueError("a target report needs p_ned_m or lat/lon/alt")


@dataclass(frozen=True, slots=True)
class CommandAck:
    """Outcome of a COMMAND_LONG: accepted, or rejected with its MAV_RESULT name."""

    command: int
    command_name: str
    result: int
    result_name: str
    accepted: bool
    attempts: int
    param1: float = 0.0  # tells SET_MESSAGE_INTERVAL requests apart (message id)


@dataclass(frozen=True, slots=True)
class CommandTimeout:
    """A COMMAND_LONG got no final COMMAND_ACK after all retries."""

    command: int
    command_name: str
    attempts: int
    param1: float = 0.0


@dataclass(frozen=True, slots=True)
class ModeChanged:
    """The autopilot's PX4 mode changed (``previous`` is None on the first heartbeat)."""

    previous: str | None
    mode: str
    main_mode: int
    sub_mode: int


@dataclass(frozen=True, slots=True)
class ArmedChanged:
    """MAV_MODE_FLAG_SAFETY_ARMED of the autopilot's base_mode changed."""

    armed: bool


@dataclass(frozen=True, slots=True)
class LandedState:
    """EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE), emitted on change."""

    landed_state: int
    name: str

    @property
    def on_ground(self) -> bool:
        return self.landed_state == 1  # MAV_LANDED_STATE_ON_GROUND


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A WGS-84 point: latitude/longitude (deg) and altitude (m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        _set(self, "lat_deg", _finite("lat_deg", self.lat_deg, -90.0, 90.0))
        _set(self, "lon_deg", _finite("lon_deg", self.lon_deg, -180.0, 180.0))
        _set(self, "alt_m", _finite("alt_m", self.alt_m, MIN_ALT_M, MAX_ALT_M))


@dataclass(frozen=True, slots=True)
class HomePosition:
    """HOME_POSITION: home as a geodetic point and in local NED (m)."""

    origin: GeoPoint
    p_ned_m: Vec3

    def __post_init__(self) -> None:
        _set(self, "p_ned_m", _vector("p_ned_m", self.p_ned_m, 3, MAX_POSITION_M))


@dataclass(frozen=True, slots=True)
class GpsOrigin:
    """GPS_GLOBAL_ORIGIN: the geodetic point where local NED is (0, 0, 0)."""

    origin: GeoPoint


@dataclass(frozen=True, slots=True)
class AutopilotRebooted:
    """time_boot_ms jumped back by more than the reboot threshold: the autopilot restarted.

    The session stops sending setpoints until the app calls ``acknowledge_reboot()``;
    it never re-arms or re-enters OFFBOARD by itself.
    """

    time_boot_ms_before: int
    time_boot_ms_after: int


@dataclass(frozen=True, slots=True)
class AttitudeTargetEcho:
    """ATTITUDE_TARGET: the body-rate setpoint (FRD, rad/s) the autopilot is flying.

    PX4 streams it on the onboard link (10 Hz) once a new rate setpoint has reached its rate
    controller; in body-rate OFFBOARD only the rates are ours (its thrust and time_boot_ms
    belong to an older attitude setpoint), so only the rates are compared with what was sent.
    """

    time_boot_ms: int
    omega_frd_rad_s: Vec3
    thrust_norm: float

    def __post_init__(self) -> None:
        _set(self, "omega_frd_rad_s",
             _vector("omega_frd_rad_s", self.omega_frd_rad_s, 3, MAX_RATE_RAD_S))
        _set(self, "thrust_norm", _finite("thrust_norm", self.thrust_norm, -10.0, 10.0))


@dataclass(frozen=True, slots=True)
class LinkTiming:
    """One answered TIMESYNC exchange and the link estimates after it (companion/link/timesync).

    Times in the companion's clock (s) except ``rtt_autopilot_s`` (the recent median RTT in
    autopilot seconds: what the flight core, which runs on autopilot time, waits for an echo).
    """

    rtt_s: float
    rtt_median_s: float
    rtt_autopilot_s: float
    offset_s: float | None  # autopilot time - local time, s
    clock_rate: float  # autopilot s per local s
    delay_median_s: float | None  # one-way age of telemetry, recent median, s
    used: str  # what the sample did: filter, high_rtt, deviation, reset
    uplink_median_s: float | None = None  # one-way delay of the requests, recent median, s


@dataclass(frozen=True, slots=True)
class LinkWarning:
    """Bad or rejected input of one kind, at most once per kind per warning period.

    ``count`` is how many occurred since the previous warning of that kind.
    """

    kind: str
    count: int
    detail: str


@dataclass(frozen=True, slots=True)
class AutopilotVersion:
    """AUTOPILOT_VERSION of the autopilot (asked for with MAV_CMD_REQUEST_MESSAGE 148):
    ``uid`` tells the built-in mock (b"MOCK") from a real PX4."""

    uid: int
    flight_sw_version: int


Event = (
    AutopilotConnected
    | AutopilotLost
    | AutopilotHeartbeat
    | LocalPosition
    | AttitudeQuaternion
    | TargetReport
    | CommandAck
    | CommandTimeout
    | ModeChanged
    | ArmedChanged
    | LandedState
    | HomePosition
    | GpsOrigin
    | AutopilotRebooted
    | AutopilotVersion
    | AttitudeTargetEcho
    | LinkTiming
    | LinkWarning
)
