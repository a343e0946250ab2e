"""Configuration of the mock autopilot: frozen dataclasses built from TOML and validated on load.

Every table of ``configs/mock.toml`` maps to one dataclass below; a file must give every key of
every table (so a reader of the file sees the whole vehicle), or start with
``extends = "other.toml"`` (relative to the file) and give only what differs, key by key; an
unknown key, a missing key, a wrong type or a negative value where a quantity cannot be negative
is a :class:`ConfigError` naming the key and the file.  ``default_config()`` gives the same
values as the shipped ``configs/mock.toml`` (a test keeps the two in step) for runs without
``--config``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Names of the telemetry streams a link can carry, as MAVLink spells them (lower case).
STREAM_NAMES = (
    "heartbeat", "sys_status", "extended_sys_state", "attitude", "attitude_quaternion",
    "local_position_ned", "global_position_int", "highres_imu", "home_position",
    "gps_global_origin", "attitude_target", "statustext",
)


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message names key and file."""


def _signed() -> Any:
    """Field metadata: this numeric key may be negative (latitudes, longitudes)."""
    return field(metadata={"signed": True})


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """UDP links, as PX4 SITL opens them (onboard = offboard API link, gcs = ground station)."""

    bind_address: str = "127.0.0.1"  # local address both links bind to (0.0.0.0: every interface)
    onboard_local_port: int = 14580  # PX4 SITL: 14580 + instance
    onboard_remote_address: str = "127.0.0.1"
    onboard_remote_port: int = 14540  # PX4 SITL: 14540 + instance (MAVSDK / companion)
    gcs_local_port: int = 18570  # PX4 SITL: 18570 + instance
    gcs_remote_address: str = "127.0.0.1"
    gcs_remote_port: int = 14550  # QGroundControl / MAVProxy
    # PX4's MAV_X_RATE of the onboard link, B/s: streams (but HEARTBEAT) are slowed together
    # when their nominal bytes exceed it (Mavlink::update_rate_mult); 0 = no limit.  PX4 on a
    # serial port with MAV_X_RATE 0 uses baudrate / 20 (half the 8N1 byte rate).
    onboard_data_rate_bytes_s: float = 0.0


@dataclass(frozen=True, slots=True)
class HomeConfig:
    """Home = EKF origin = origin of the flight frame (NED), as PX4 SITL's default location."""

    lat_deg: float = _signed()
    lon_deg: float = _signed()
    alt_amsl_m: float = _signed()


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """The truth the controller does not know: model (1)-(2) and disturbance (41)."""

    mass_kg: float = 0.53  # m, true mass
    gravity_m_s2: float = 9.81  # g
    disturbance: bool = True  # d from (41) on
    noise_sample_s: float = 0.001  # hold interval of the white noise w in (41), s
    seed: int = 1  # seed of the disturbance noise generator
    physics_dt_s: float = 0.001  # integration step, s (1 kHz)


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """What a real vehicle adds to the rigid body: actuator scale, rate loop, limits, ground."""

    thrust_max_n: float = 10.4  # T_max: thrust at normalized thrust 1.0, N
    rate_delay_s: float = 0.0  # pure delay of the commanded body rates before the rate loop, s
    rate_tau_s: float = 0.02  # first-order time constant of the rate loop, s (0 = ideal)
    thrust_tau_s: float = 0.0  # first-order time constant of the thrust (motors), s (0 = ideal)
    drag_n_per_m_s: float = 0.0  # linear drag: force -k v on the body, N per m/s (SIH_KDV)
    # angular acceleration per unit differential motor command a (motors at thrust +- a, each
    # within [0, 1]): 4 L T_rotor_max / I for roll/pitch, 4 Q_max / I_zz for yaw, rad/s^2
    # (0: no limit); with it the motors' range bounds the rate loop (vehicle.py)
    roll_pitch_accel_rad_s2: float = 0.0
    yaw_accel_rad_s2: float = 0.0
    # "first_order": rate_delay_s + rate_tau_s; "px4": rate_delay_s, then PX4's rate PID (below),
    # allocation, motor lag thrust_tau_s and the *_accel_rad_s2 inertia (sitl_mock.rateloop)
    rate_loop: str = "first_order"
    rate_p_roll_pitch: float = 0.15  # MC_ROLLRATE_P, MC_PITCHRATE_P: normalized torque per rad/s
    rate_i_roll_pitch: float = 0.2  # MC_ROLLRATE_I, MC_PITCHRATE_I: per rad
    rate_d_roll_pitch: float = 0.003  # MC_ROLLRATE_D, MC_PITCHRATE_D: per rad/s^2
    rate_p_yaw: float = 0.2  # MC_YAWRATE_P, per rad/s
    rate_i_yaw: float = 0.1  # MC_YAWRATE_I, per rad
    rate_i_limit: float = 0.3  # MC_RR_INT_LIM: integrator limit, normalized torque
    # differential motor command per unit normalized torque: PX4 normalizes a quad X's roll and
    # pitch columns to 1/sqrt(2) per motor, yaw to 1
    torque_to_motor_roll_pitch: float = 0.7071
    torque_to_motor_yaw: float = 1.0
    angular_damping_1_s: float = 0.0  # SIH_KDW / I: aerodynamic damping of the rates, 1/s
    rate_max_roll_pitch_rad_s: float = 3.8  # |p|, |q| limit, rad/s (PX4 MC_*RATE_MAX 220 deg/s)
    rate_max_yaw_rad_s: float = 3.5  # |r| limit, rad/s (MC_YAWRATE_MAX 200 deg/s)
    ground_contact: bool = True  # no sinking below z = 0 (ground at home altitude)


@dataclass(frozen=True, slots=True)
class EstimateConfig:
    """What the telemetry reports instead of the truth: an estimator's error model.

    Applied to LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE and ATTITUDE_QUATERNION (the
    ground-truth file stays exact).  Per axis: the truth of ``*_delay_s`` ago, plus a slowly
    varying error (std ``*_drift_*``, a Gauss-Markov process of time constant ``*_drift_tau_s``
    low-passed with the same: autocorrelation 1/e after 2.15 ``*_drift_tau_s``), plus white
    noise (std ``*_noise_*``, drawn per reported sample); the estimator's period
    ``sample_period_s``; in flight, fast rate errors ``flight_rate_noise_*`` (sitl_mock.estimate).
    """

    seed: int = 3  # seed of the estimate's noise generator
    position_noise_m: float = 0.0  # white noise std per axis, m
    velocity_noise_m_s: float = 0.0  # white noise std per axis, m/s
    attitude_noise_rad: float = 0.0  # white noise std per body axis (small rotation), rad
    rate_noise_rad_s: float = 0.0  # white noise std of the reported body rates, rad/s
    # in flight only: a fast Gauss-Markov error on the reported rates (PX4 + SIH's flying gyro
    # path carries it, roll twice pitch), std per axis, rad/s, and its correlation time, s
    flight_rate_noise_roll_rad_s: float = 0.0
    flight_rate_noise_pitch_rad_s: float = 0.0
    flight_rate_noise_yaw_rad_s: float = 0.0
    flight_rate_noise_tau_s: float = 0.03
    position_drift_xy_m: float = 0.0  # std of the slow error, north and east, m
    position_drift_z_m: float = 0.0  # std of the slow error, down, m
    velocity_drift_xy_m_s: float = 0.0  # std of the slow error, north and east, m/s
    velocity_drift_z_m_s: float = 0.0  # std of the slow error, down, m/s
    attitude_drift_rad: float = 0.0  # std of the slow error per body axis, rad
    position_drift_tau_s: float = 2.5  # time constant of both stages of the slow errors, s
    velocity_drift_tau_s: float = 2.5  # s
    attitude_drift_tau_s: float = 2.5  # s
    ground_drift_scale: float = 1.0  # slow errors' std on the ground / in flight
    position_delay_s: float = 0.0  # position reported this late, s
    velocity_delay_s: float = 0.0  # velocity reported this late, s
    attitude_delay_s: float = 0.0  # attitude and body rates reported this late, s
    sample_period_s: float = 0.0  # the estimator's period: messages carry its last sample, s


@dataclass(frozen=True, slots=True)
class AutopilotConfig:
    """PX4 parameters the mock implements (names as PX4's, lower case, unit suffixed)."""

    com_of_loss_t_s: float = 1.0  # COM_OF_LOSS_T: offboard setpoint timeout, s
    com_obl_rc_act: int = 5  # COM_OBL_RC_ACT: 0 position, 3 return, 4 land, 5 hold
    com_disarm_land_s: float = 2.0  # COM_DISARM_LAND: disarm after landing, s
    com_disarm_prflt_s: float = 10.0  # COM_DISARM_PRFLT: disarm if no takeoff, s
    mis_takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT: takeoff height above home, m
    rtl_return_alt_m: float = 5.0  # RTL_RETURN_ALT: return height above home, m
    mpc_land_speed_m_s: float = 0.7  # MPC_LAND_SPEED: descent speed in LAND, m/s
    mpc_tko_speed_m_s: float = 1.5  # MPC_TKO_SPEED: climb speed in TAKEOFF, m/s


@dataclass(frozen=True, slots=True)
class CascadeConfig:
    """PX4-like position/attitude cascade (mc_pos_control, mc_att_control), mock-scaled gains."""

    mpc_xy_p: float = 0.95  # MPC_XY_P: position P, 1/s
    mpc_z_p: float = 1.0  # MPC_Z_P: altitude P, 1/s
    mpc_xy_vel_p_acc: float = 1.8  # MPC_XY_VEL_P_ACC: velocity P, (m/s^2)/(m/s)
    mpc_xy_vel_i_acc: float = 0.4  # MPC_XY_VEL_I_ACC: velocity I, (m/s^2)/m
    mpc_xy_vel_d_acc: float = 0.2  # MPC_XY_VEL_D_ACC: velocity D, m/s^2/(m/s^2)
    mpc_z_vel_p_acc: float = 4.0  # MPC_Z_VEL_P_ACC
    mpc_z_vel_i_acc: float = 2.0  # MPC_Z_VEL_I_ACC
    mpc_z_vel_d_acc: float = 0.0  # MPC_Z_VEL_D_ACC
    mpc_xy_vel_max_m_s: float = 3.0  # MPC_XY_VEL_MAX, m/s
    mpc_z_vel_max_up_m_s: float = 3.0  # MPC_Z_VEL_MAX_UP, m/s
    mpc_z_vel_max_dn_m_s: float = 1.5  # MPC_Z_VEL_MAX_DN, m/s
    mpc_tiltmax_air_deg: float = 35.0  # MPC_TILTMAX_AIR, deg
    mpc_thr_hover: float = 0.5  # MPC_THR_HOVER: normalized hover thrust estimate
    mc_roll_p: float = 6.5  # MC_ROLL_P: attitude P, 1/s
    mc_pitch_p: float = 6.5  # MC_PITCH_P, 1/s
    mc_yaw_p: float = 2.8  # MC_YAW_P, 1/s
    control_dt_s: float = 0.004  # cascade period, s (250 Hz, as mc_att_control)


@dataclass(frozen=True, slots=True)
class StreamRates:
    """Telemetry rates of one link, Hz (0 = off). Changeable at run time by SET_MESSAGE_INTERVAL."""

    heartbeat: float = 1.0
    sys_status: float = 1.0
    extended_sys_state: float = 1.0
    attitude: float = 100.0
    attitude_quaternion: float = 50.0
    local_position_ned: float = 30.0
    global_position_int: float = 50.0
    highres_imu: float = 50.0
    home_position: float = 0.5
    gps_global_origin: float = 0.1
    attitude_target: float = 10.0  # PX4's onboard link: the rate setpoint it flies (an echo)
    # PX4 asks STATUSTEXT at 20 Hz on both links; the mock has no texts to send, but PX4's
    # data-rate budget counts the stream's full frame at that rate all the same (telemetry.py)
    statustext: float = 20.0


GCS_DEFAULT_RATES = StreamRates(
    attitude=20.0, attitude_quaternion=10.0, local_position_ned=5.0, global_position_int=5.0,
    highres_imu=1.0, attitude_target=2.0,
)


@dataclass(frozen=True, slots=True)
class TelemetryConfig:
    onboard: StreamRates = StreamRates()
    gcs: StreamRates = GCS_DEFAULT_RATES


@dataclass(frozen=True, slots=True)
class TargetConfig:
    """The moving target: a second MAVLink system flying reference (40) about home."""

    enabled: bool = True
    system_id: int = 2
    component_id: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    rate_hz: float = 20.0  # report rate, Hz
    noise_m: float = 0.0  # std. dev. of Gaussian position noise on each axis, m
    dropout_prob: float = 0.0  # probability that a report is not sent
    seed: int = 2
    message: str = "follow_target"  # or "local_position_ned"


@dataclass(frozen=True, slots=True)
class TruthConfig:
    rate_hz: float = 100.0  # ground-truth record rate, Hz (simulated time)


@dataclass(frozen=True, slots=True)
class MockConfig:
    link: LinkConfig = LinkConfig()
    home: HomeConfig = HomeConfig(47.397742, 8.545594, 488.0)
    plant: PlantConfig = PlantConfig()
    vehicle: VehicleConfig = VehicleConfig()
    estimate: EstimateConfig = EstimateConfig()
    autopilot: AutopilotConfig = AutopilotConfig()
    cascade: CascadeConfig = CascadeConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    target: TargetConfig = TargetConfig()
    truth: TruthConfig = TruthConfig()

    def __post_init__(self) -> None:
        validate(self, "<config>")


def default_config() -> MockConfig:
    """The values of the shipped configs/mock.toml."""
    return MockConfig()


MAX_VEHICLE_TIME_S = 1.0  # longest delay or time constant a vehicle/estimate key may take, s
_PORT_KEYS = ("onboard_local_port", "onboard_remote_port", "gcs_local_port", "gcs_remote_port")


def validate(cfg: MockConfig, source: str) -> None:
    """Cross-field checks the types cannot express; raise ConfigError naming key and source."""
    for key in _PORT_KEYS:
        port = getattr(cfg.link, key)
        if not 0 <= port <= 65535:
            raise ConfigError(f"{source}: link.{key} = {port} is not a UDP port")
    if cfg.link.onboard_local_port == cfg.link.gcs_local_port and cfg.link.gcs_local_port != 0:
        raise ConfigError(f"{source}: link.gcs_local_port equals link.onboard_local_port")
    if not cfg.plant.mass_kg > 0.0:
        raise ConfigError(f"{source}: plant.mass_kg must be > 0")
    if not cfg.plant.physics_dt_s > 0.0 or cfg.plant.physics_dt_s > 0.001 + 1e-12:
        raise ConfigError(f"{source}: plant.physics_dt_s must be in (0, 0.001] s")
    if not cfg.plant.noise_sample_s > 0.0:
        raise ConfigError(f"{source}: plant.noise_sample_s must be > 0")
    if not cfg.vehicle.thrust_max_n > 0.0:
        raise ConfigError(f"{source}: vehicle.thrust_max_n must be > 0")
    if cfg.vehicle.rate_loop not in ("first_order", "px4"):
        raise ConfigError(f"{source}: vehicle.rate_loop must be 'first_order' or 'px4'")
    if cfg.vehicle.rate_loop == "px4" and not (
            cfg.vehicle.roll_pitch_accel_rad_s2 > 0.0 and cfg.vehicle.yaw_accel_rad_s2 > 0.0):
        raise ConfigError(f"{source}: vehicle.rate_loop = 'px4' needs "
                          "vehicle.roll_pitch_accel_rad_s2 and yaw_accel_rad_s2 > 0")
    for key in ("rate_delay_s", "rate_tau_s", "thrust_tau_s"):
        if getattr(cfg.vehicle, key) > MAX_VEHICLE_TIME_S:
            raise ConfigError(f"{source}: vehicle.{key} must be at most {MAX_VEHICLE_TIME_S} s")
    for key in ("position_delay_s", "velocity_delay_s", "attitude_delay_s", "sample_period_s"):
        if getattr(cfg.estimate, key) > MAX_VEHICLE_TIME_S:
            raise ConfigError(f"{source}: estimate.{key} must be at most {MAX_VEHICLE_TIME_S} s")
    for key in ("position_drift_tau_s", "velocity_drift_tau_s", "attitude_drift_tau_s",
                "flight_rate_noise_tau_s"):
        if not getattr(cfg.estimate, key) > 0.0:
            raise ConfigError(f"{source}: estimate.{key} must be > 0")
    if cfg.autopilot.com_obl_rc_act not in (0, 3, 4, 5):
        raise ConfigError(f"{source}: autopilot.com_obl_rc_act must be 0, 3, 4 or 5")
    if not 0.0 < cfg.cascade.mpc_thr_hover < 1.0:
        raise ConfigError(f"{source}: cascade.mpc_thr_hover must be in (0, 1)")
    if not cfg.cascade.control_dt_s > 0.0:
        raise ConfigError(f"{source}: cascade.control_dt_s must be > 0")
    if not 1 <= cfg.target.system_id <= 255 or cfg.target.system_id == 1:
        raise ConfigError(f"{source}: target.system_id must be in 2..255")
    if not 0 <= cfg.target.component_id <= 255:
        raise ConfigError(f"{source}: target.component_id must be in 0..255")
    if not 0.0 <= cfg.target.dropout_prob <= 1.0:
        raise ConfigError(f"{source}: target.dropout_prob must be in [0, 1]")
    if cfg.target.message not in ("follow_target", "local_position_ned"):
        raise ConfigError(
            f"{source}: target.message must be 'follow_target' or 'local_position_ned'")
    if not -90.0 <= cfg.home.lat_deg <= 90.0 or not -180.0 <= cfg.home.lon_deg <= 180.0:
        raise ConfigError(f"{source}: home.lat_deg/lon_deg out of range")


def _build(cls: type, table: Any, prefix: str, source: str) -> Any:
    """Build dataclass ``cls`` from a TOML table: every key required, no unknown key."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{prefix}] must be a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            raise ConfigError(f"{source}: unknown key '{prefix}.{key}'")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        path = f"{prefix}.{name}"
        if name not in table:
            raise ConfigError(f"{source}: missing key '{path}'")
        value = table[name]
        if dataclasses.is_dataclass(f.default):
            values[name] = _build(type(f.default), value, path, source)
            continue
        kind = type(f.default) if f.default is not dataclasses.MISSING else float
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{source}: '{path}' must be true or false")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{source}: '{path}' must be an integer")
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{source}: '{path}' must be a number")
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"{source}: '{path}' must be finite")
        elif kind is str:
            if not isinstance(value, str):
                raise ConfigError(f"{source}: '{path}' must be a string")
        if kind in (int, float) and value < 0 and not f.metadata.get("signed", False):
            raise ConfigError(f"{source}: '{path}' must not be negative, got {value}")
        values[name] = value
    return cls(**values)


def _build_root(table: dict[str, Any], source: str) -> MockConfig:
    fields = {f.name: f for f in dataclasses.fields(MockConfig)}
    for key in table:
        if key not in fields:
            raise ConfigError(f"{source}: unknown table '[{key}]'")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in table:
            raise ConfigError(f"{source}: missing table '[{name}]'")
        values[name] = _build(type(f.default), table[name], name, source)
    try:
        return MockConfig(**values)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("<config>", source)) from None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with the keys of ``over`` replacing its own, tables merged key by key."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_table(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML table of ``path`` with ``extends`` resolved (bases may extend further bases)."""
    source = str(path)
    try:
        with open(path, "rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    base_name = table.pop("extends", None)
    if base_name is None:
        return table
    if not isinstance(base_name, str):
        raise ConfigError(f"{source}: 'extends' must be a file name (a string)")
    base_path = (path.parent / base_name).resolve()
    if base_path in chain or base_path == path.resolve():
        raise ConfigError(f"{source}: 'extends' makes a cycle through {base_path}")
    return _merge(_read_table(base_path, chain + (path.resolve(),)), table)


def load_config(path: str | Path) -> MockConfig:
    """Read and validate a mock configuration file (TOML), ``extends`` resolved."""
    return _build_root(_read_table(Path(path)), str(path))


def with_instance(cfg: MockConfig, instance: int) -> MockConfig:
    """Shift the ports by ``instance`` as PX4 SITL does (14540+N, 14580+N, 18570+N)."""
    if instance == 0:
        return cfg
    link = cfg.link
    return dataclasses.replace(cfg, link=dataclasses.replace(
        link,
        onboard_local_port=link.onboard_local_port + instance,
        onboard_remote_port=link.onboard_remote_port + instance,
        gcs_local_port=link.gcs_local_port + instance,
    ))


def rates_hz(rates: StreamRates) -> dict[str, float]:
    return {name: float(getattr(rates, name)) for name in STREAM_NAMES}
