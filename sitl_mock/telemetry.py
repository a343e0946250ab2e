"""Telemetry of the mock: per-link stream scheduler and the MAVLink messages PX4 streams.

The scheduler keeps, per stream, an interval in simulated seconds (0 = off) and the next due
time; SET_MESSAGE_INTERVAL changes one stream (-1 off, 0 default).  The builders turn the truth
state into the messages with PX4's units (``time_boot_ms`` is simulated milliseconds since boot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.config import STREAM_NAMES, HomeConfig
from sitl_mock.dynamics import Mat3, Vec3
from sitl_mock.geo import ned_to_lla

STREAM_IDS = {
    "heartbeat": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "sys_status": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "extended_sys_state": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "attitude": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "attitude_quaternion": mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "local_position_ned": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "global_position_int": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "highres_imu": mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
    "home_position": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "gps_global_origin": mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    "attitude_target": mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    "statustext": mavlink.MAVLINK_MSG_ID_STATUSTEXT,
}
#: streams the mock schedules but never sends: PX4 sends a STATUSTEXT only when a text is
#: queued, yet Mavlink::update_rate_mult counts its 66 B frame at its configured rate (20 Hz
#: on the onboard link: 1 320 B/s), which at MAV_X_RATE 2880 B/s slowed every other stream of
#: a SiK radio's downlink plan by 0.72 on PX4 SITL ("tx rate mult: 0.720", 2026-12-24)
SILENT_STREAMS = ("statustext",)
STREAM_BY_ID = {v: k for k, v in STREAM_IDS.items()}
assert tuple(STREAM_IDS) == STREAM_NAMES
# MAVLink 2 frame of each stream at its full payload, B (10 header + payload + 2 CRC), as PX4's
# MavlinkStream::get_size() counts it for the data-rate budget
STREAM_FRAME_BYTES = {k: 12 + mavlink.mavlink_map[v].unpacker.size for k, v in STREAM_IDS.items()}
CONST_RATE_STREAMS = ("heartbeat",)  # PX4: const_rate() streams are never slowed
MIN_RATE_MULT = 0.05  # PX4: "never drops below 5 % so that something is always sent"

# SYS_STATUS sensor bits the mock reports present, enabled and healthy.
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
MAG_FIELD_NED_GAUSS = (0.21, 0.01, 0.42)  # roughly Zurich


@dataclass(slots=True)
class Scheduler:
    """Stream intervals and due times of one link (mutable; owned by the autopilot).

    ``data_rate_bytes_s`` > 0 is PX4's MAV_X_RATE: when the streams' nominal bytes per second
    exceed it, every stream but HEARTBEAT is slowed by one factor ``rate_mult`` (PX4's
    Mavlink::update_rate_mult: (rate - const) / streams, at most 1, at least 0.05), so that a
    radio link is never flooded and commands still get through; a SET_MESSAGE_INTERVAL that
    turns streams off raises it again.
    """

    default_interval_s: dict[str, float]
    interval_s: dict[str, float]
    next_due_s: dict[str, float]
    data_rate_bytes_s: float = 0.0
    rate_mult: float = 1.0

    @classmethod
    def from_rates(cls, rates_hz: dict[str, float], t0_s: float,
                   data_rate_bytes_s: float = 0.0) -> Scheduler:
        iv = {k: (1.0 / hz if hz > 0.0 else 0.0) for k, hz in rates_hz.items()}
        sched = cls(dict(iv), dict(iv), {k: t0_s for k in iv}, data_rate_bytes_s)
        sched._update_rate_mult()
        return sched

    def _update_rate_mult(self) -> None:
        if not self.data_rate_bytes_s > 0.0:
            self.rate_mult = 1.0
            return
        const = rate = 0.0
        for name, iv in self.interval_s.items():
            if iv > 0.0:
                b = STREAM_FRAME_BYTES.get(name, 0) / iv
                if name in CONST_RATE_STREAMS:
                    const += b
                else:
                    rate += b
        mult = (self.data_rate_bytes_s - const) / rate if rate > 0.0 else 1.0
        self.rate_mult = min(max(mult, MIN_RATE_MULT), 1.0)

    def effective_interval_s(self, name: str) -> float:
        """The interval the stream is sent at now (its own, slowed by ``rate_mult``), s."""
        iv = self.interval_s[name]
        return iv if name in CONST_RATE_STREAMS else iv / self.rate_mult

    def set_interval_us(self, name: str, interval_us: float, t_s: float) -> None:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 interval in microseconds."""
        if interval_us < 0:
            self.interval_s[name] = 0.0
        elif interval_us == 0:
            self.interval_s[name] = self.default_interval_s[name]
        else:
            self.interval_s[name] = interval_us * 1e-6
        self.next_due_s[name] = t_s
        self._update_rate_mult()

    def due(self, t_s: float) -> list[str]:
        """Streams due at ``t_s``; advances their due times (no burst catch-up after a gap)."""
        out = []
        for name in self.interval_s:
            iv = self.effective_interval_s(name)
            if iv > 0.0 and t_s >= self.next_due_s[name] - 1e-9:
                out.append(name)
                nxt = self.next_due_s[name] + iv
                self.next_due_s[name] = nxt if nxt > t_s else t_s + iv
        return out

    def next_time_s(self) -> float:
        times = [self.next_due_s[k] for k, iv in self.interval_s.items() if iv > 0.0]
        return min(times) if times else math.inf


def quaternion_wxyz(r: Mat3) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of the body->NED rotation R (row-major), w >= 0."""
    tr = r[0] + r[4] + r[8]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (r[7] - r[5]) / s, (r[2] - r[6]) / s, (r[3] - r[1]) / s)
    elif r[0] > r[4] and r[0] > r[8]:
        s = math.sqrt(1.0 + r[0] - r[4] - r[8]) * 2.0
        q = ((r[7] - r[5]) / s, 0.25 * s, (r[1] + r[3]) / s, (r[2] + r[6]) / s)
    elif r[4] > r[8]:
        s = math.sqrt(1.0 + r[4] - r[0] - r[8]) * 2.0
        q = ((r[2] - r[6]) / s, (r[1] + r[3]) / s, 0.25 * s, (r[5] + r[7]) / s)
    else:
        s = math.sqrt(1.0 + r[8] - r[0] - r[4]) * 2.0
        q = ((r[3] - r[1]) / s, (r[2] + r[6]) / s, (r[5] + r[7]) / s, 0.25 * s)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def rotation_from_quaternion(q_wxyz: tuple[float, float, float, float]) -> Mat3:
    w, x, y, z = q_wxyz
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )


def euler_rpy(r: Mat3) -> Vec3:
    """Roll, pitch, yaw (rad, ZYX as MAVLink ATTITUDE) of R body->NED."""
    return (math.atan2(r[7], r[8]), -math.asin(max(-1.0, min(1.0, r[6]))), math.atan2(r[3], r[0]))


def _body(r: Mat3, v: Vec3) -> Vec3:
    """R^T v: a NED vector in body axes."""
    return (r[0] * v[0] + r[3] * v[1] + r[6] * v[2], r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
            r[2] * v[0] + r[5] * v[1] + r[8] * v[2])


def home_position(home: HomeConfig, t_s: float) -> object:
    return mavlink.MAVLink_home_position_message(
        round(home.lat_deg * 1e7), round(home.lon_deg * 1e7),
        round(home.alt_amsl_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        int(t_s * 1e6),
    )


def gps_global_origin(home: HomeConfig, t_s: float) -> object:
    return mavlink.MAVLink_gps_global_origin_message(
        round(home.lat_deg * 1e7), round(home.lon_deg * 1e7),
        round(home.alt_amsl_m * 1000), int(t_s * 1e6),
    )


def attitude(t_ms: int, r: Mat3, w: Vec3) -> object:
    roll, pitch, yaw = euler_rpy(r)
    return mavlink.MAVLink_attitude_message(t_ms, roll, pitch, yaw, w[0], w[1], w[2])


def attitude_quaternion(t_ms: int, r: Mat3, w: Vec3) -> object:
    q = quaternion_wxyz(r)
    return mavlink.MAVLink_attitude_quaternion_message(
        t_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0])


def local_position_ned(t_ms: int, p: Vec3, v: Vec3) -> object:
    return mavlink.MAVLink_local_position_ned_message(t_ms, p[0], p[1], p[2], v[0], v[1], v[2])


def global_position_int(t_ms: int, home: HomeConfig, p: Vec3, v: Vec3, r: Mat3) -> object:
    lat, lon, alt = ned_to_lla(p[0], p[1], p[2], home.lat_deg, home.lon_deg, home.alt_amsl_m)
    hdg = math.degrees(math.atan2(r[3], r[0])) % 360.0
    return mavlink.MAVLink_global_position_int_message(
        t_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round(-p[2] * 1000), _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100),
        round(hdg * 100) % 36000,
    )


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


def highres_imu(t_s: float, r: Mat3, w: Vec3, acc_ned_m_s2: Vec3, g: float, alt_m: float) -> object:
    """Specific force (accelerometer, body FRD) = R^T (a - g e3); gyro = body rates."""
    f = _body(r, (acc_ned_m_s2[0], acc_ned_m_s2[1], acc_ned_m_s2[2] - g))
    mag = _body(r, MAG_FIELD_NED_GAUSS)
    p_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588
    return mavlink.MAVLink_highres_imu_message(
        int(t_s * 1e6), f[0], f[1], f[2], w[0], w[1], w[2], mag[0], mag[1], mag[2], p_hpa, 0.0,
        alt_m, 20.0, 0x1FFF, 0,
    )


def attitude_target(t_ms: int, w: Vec3, thrust_norm: float) -> object:
    """ATTITUDE_TARGET as PX4 streams it in body-rate OFFBOARD: type_mask 0, the rate setpoint."""
    return mavlink.MAVLink_attitude_target_message(
        t_ms, 0, [1.0, 0.0, 0.0, 0.0], w[0], w[1], w[2], thrust_norm)


def sys_status() -> object:
    return mavlink.MAVLink_sys_status_message(
        SENSORS, SENSORS, SENSORS, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0)


def extended_sys_state(landed_state: int) -> object:
    return mavlink.MAVLink_extended_sys_state_message(
        mavlink.MAV_VTOL_STATE_UNDEFINED, landed_state)


def autopilot_version() -> object:
    caps = (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    )
    version = (1 << 24) | (14 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    return mavlink.MAVLink_autopilot_version_message(
        caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x4D4F434B, [0] * 18)
