"""Session configuration, constants and the small values the session hands out.

Kept apart from ``session.py`` so the state machine reads on its own and the app can
build a config (from TOML) without importing the machinery.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.link import events as ev
from companion.link.codec import DecodedFrame, dialect

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512

DEFAULT_STREAMS_US: tuple[tuple[int, int], ...] = (
    (dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10_000),  # 100 Hz
    (dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 10_000),  # 100 Hz
    (dialect.MAVLINK_MSG_ID_HOME_POSITION, 1_000_000),  # 1 Hz
    (dialect.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 1_000_000),  # 1 Hz
    (dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000),  # 5 Hz
)
FAST_STREAMS = (dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED, dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)

#: Streams PX4 sends on its onboard link that the flight never reads, switched off with
#: SET_MESSAGE_INTERVAL interval -1 after the wanted streams are set up.  Measured on PX4 SITL
#: (SIH, onboard link, builtin reference, 8 s of tracking): ODOMETRY alone was 37 % of the
#: downlink bytes; with these off the downlink fell from 19.6 to 10.2-13.0 kB per second of PX4
#: time over the whole flight, 20.5 to 9.4-9.7 kB/s while tracking (8.4 of them the two 100 Hz
#: state streams).  Kept on purpose (not listed): HEARTBEAT, the wanted streams above,
#: COMMAND_ACK, SYS_STATUS and BATTERY_STATUS (health), TIMESYNC, PING and SYSTEM_TIME (link
#: timing), ATTITUDE_TARGET (PX4's echo of the body rates it received: a later issue uses it),
#: CURRENT_MODE / AVAILABLE_MODES (sent on change), MISSION_CURRENT, STATUSTEXT.
DEFAULT_STREAMS_OFF: tuple[int, ...] = (
    dialect.MAVLINK_MSG_ID_ODOMETRY,  # 331, 30 Hz, 244 B: position, velocity, attitude again
    dialect.MAVLINK_MSG_ID_ATTITUDE,  # 30, Euler angles of ATTITUDE_QUATERNION
    dialect.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,  # 33, the local position in WGS84
    dialect.MAVLINK_MSG_ID_HIGHRES_IMU,  # 105, raw IMU
    dialect.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,  # 36, motor outputs
    dialect.MAVLINK_MSG_ID_GPS_RAW_INT,  # 24, raw GNSS fix
    dialect.MAVLINK_MSG_ID_ALTITUDE,  # 141, altitudes of several references
    dialect.MAVLINK_MSG_ID_VFR_HUD,  # 74, HUD figures
    dialect.MAVLINK_MSG_ID_DISTANCE_SENSOR,  # 132, range finder
    dialect.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,  # 85, PX4's own position setpoint
    dialect.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,  # 87, ... in WGS84
    dialect.MAVLINK_MSG_ID_ESTIMATOR_STATUS,  # 230, EKF2 test ratios
    dialect.MAVLINK_MSG_ID_SCALED_PRESSURE,  # 29, barometer
    dialect.MAVLINK_MSG_ID_VIBRATION,  # 241, vibration levels
    dialect.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION,  # 12901, Remote ID broadcast content
    dialect.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM,  # 12904, ... idem
)


@dataclass(frozen=True, slots=True)
class SessionConfig:
    """Ids and timing of the session (ids are MAVLink ids; times in seconds)."""

    autopilot_sysid: int | None = 1  # None: adopt the first autopilot heartbeat heard
    autopilot_compid: int = 1
    own_sysid: int | None = None  # None: same system id as the autopilot, once known
    own_compid: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    target_sysid: int | None = None  # whose FOLLOW_TARGET / LOCAL_POSITION_NED is the target
    heartbeat_period_s: float = 1.0
    heartbeat_timeout_s: float = 3.0
    command_retry_s: float = 0.5
    command_attempts: int = 5
    command_in_progress_timeout_s: float = 5.0
    streams_us: tuple[tuple[int, int], ...] = DEFAULT_STREAMS_US  # (msgid, interval us)
    streams_off: tuple[int, ...] = DEFAULT_STREAMS_OFF  # msgids switched off (interval -1)
    stream_silence_s: float = 2.0  # re-request a fast stream silent this long
    reboot_threshold_ms: int = 3000  # time_boot_ms jump back that means a reboot
    warning_period_s: float = 1.0  # at most one LinkWarning per kind per period
    setpoint_gap_s: float = 0.5  # a gap this long restarts the setpoint stream
    duplicate_ack_window_s: float = 1.0  # a repeat of a final COMMAND_ACK this soon is dropped, s
    max_rate_rad_s: float = ev.MAX_RATE_RAD_S  # |body rate| above this is refused
    timesync_period_s: float = 1.0  # one TIMESYNC request this often once connected (0 = off), s

    def __post_init__(self) -> None:
        ids = [self.autopilot_sysid or 1, self.own_sysid or 1, self.target_sysid or 1]
        if not all(1 <= i <= 255 for i in ids):
            raise ValueError("system ids must be in 1..255")
        if not (0 <= self.autopilot_compid <= 255 and 0 <= self.own_compid <= 255):
            raise ValueError("component ids must be in 0..255")
        if self.command_attempts < 1 or self.command_retry_s <= 0:
            raise ValueError("command_attempts >= 1 and command_retry_s > 0 required")
        if self.heartbeat_period_s <= 0 or self.heartbeat_timeout_s <= 0:
            raise ValueError("heartbeat period and timeout must be positive")
        if self.duplicate_ack_window_s < 0:
            raise ValueError("duplicate_ack_window_s must be >= 0")
        wanted = {m for m, us in self.streams_us if us > 0}
        if wanted & set(self.streams_off):
            raise ValueError(f"streams both wanted and switched off: {sorted(wanted & set(self.streams_off))}")


@dataclass(frozen=True, slots=True)
class OutgoingDatagram:
    """One frame to transmit, with the reason it is sent (for the flight recorder)."""

    data: bytes
    msgid: int
    cause: str


@dataclass(frozen=True, slots=True)
class ReceiveResult:
    """What one received datagram held.

    Only a datagram with ``from_autopilot`` may make the autopilot link adopt its
    sender as reply address (``from_target`` likewise for a separate reference link);
    garbage or a stranger's frames never redirect replies.
    """

    frames: tuple[DecodedFrame, ...]
    errors: tuple[str, ...]
    from_autopilot: bool
    from_target: bool

    @property
    def from_peer(self) -> bool:
        """A valid frame from the autopilot or the target."""
        return self.from_autopilot or self.from_target
