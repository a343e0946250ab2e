"""Incoming messages of the mock autopilot: the command protocol, setpoints, params, ping.

Each COMMAND_LONG / COMMAND_INT (and the SET_MODE message) addressed to system 1 (or 0) and
component 1 (or 0) gets exactly one COMMAND_ACK from 1/1 on the link it came in on.  Commands are
idempotent (MAVSDK retries each one 4 times 0.5 s apart): arming an armed vehicle or selecting the
current mode is ACCEPTED and changes nothing.  Unused parameters may be NaN (MAVSDK fills them
so); a NaN in a *used* parameter is DENIED.  Anything the mock does not implement is UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import params, telemetry
from sitl_mock.codec import Counters
from sitl_mock.config import MockConfig
from sitl_mock.modes import MANUAL_MAINS, Mode, mode_from_command
from sitl_mock.offboard import OffboardInput, accept_attitude_target, accept_position_target
from sitl_mock.vehicle import VehicleState


class LinkState(Protocol):
    """What a command needs of one link: its bad-frame counters and its stream scheduler."""

    @property
    def counters(self) -> Counters: ...

    scheduler: telemetry.Scheduler


class Autopilot(Protocol):
    """The part of :class:`sitl_mock.autopilot.Autopilot` the message handlers use.

    A structural type, so that this module needs nothing from ``sitl_mock.autopilot`` (which
    imports this one): the dependency runs one way, autopilot -> commands.
    """

    cfg: MockConfig
    t_s: float
    armed: bool
    mode: Mode
    vehicle: VehicleState
    offboard: OffboardInput
    params: dict[str, float]
    clock_requests: list[float]
    ignored_other_target: int

    @property
    def links(self) -> Sequence[LinkState]: ...

    def send(self, link: int | None, msg: Any) -> None: ...

    def set_mode(self, mode: Mode, why: str) -> None: ...

    def set_armed(self, armed: bool, why: str) -> None: ...

    def offboard_alive(self) -> bool: ...

    def stream_msg(self, name: str) -> Any: ...

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (disarm in air, arm despite checks)


def _for_me(ap: Autopilot, sysid: int, compid: int | None) -> bool:
    ok = sysid in (0, 1) and (compid is None or compid in (0, 1))
    if not ok:
        ap.ignored_other_target += 1
    return ok


def handle(ap: Autopilot, link: int, msg: Any) -> None:
    kind = msg.get_type()
    if kind == "COMMAND_LONG":
        if _for_me(ap, msg.target_system, msg.target_component):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7)
            _command(ap, link, msg, msg.command, p)
    elif kind == "COMMAND_INT":
        if _for_me(ap, msg.target_system, msg.target_component):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                 msg.z)
            _command(ap, link, msg, msg.command, p)
    elif kind == "SET_ATTITUDE_TARGET":
        if _for_me(ap, msg.target_system, msg.target_component):
            if accept_attitude_target(ap.offboard, msg, ap.t_s) is not None:
                ap.links[link].counters.invalid += 1
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        if _for_me(ap, msg.target_system, msg.target_component):
            yaw = telemetry.euler_rpy(ap.vehicle.plant.r_body_to_ned)[2]
            if accept_position_target(ap.offboard, msg, ap.t_s, yaw) is not None:
                ap.links[link].counters.invalid += 1
    elif kind == "SET_MODE":
        if _for_me(ap, msg.target_system, None):
            main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
            result = _set_mode(ap, float(msg.base_mode), float(main), float(sub))
            _ack(ap, link, msg, mavlink.MAV_CMD_DO_SET_MODE, result)
    elif kind == "PING":
        if msg.target_system == 0 and msg.target_component == 0:
            ap.send(link, mavlink.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))
    elif kind == "TIMESYNC":
        # PX4 (MavlinkTimesync::handle_message): a request (tc1 == 0) is answered with
        # tc1 = hrt_absolute_time() * 1000 (boot time, us resolution, in ns) and ts1 echoed
        if msg.tc1 == 0:
            ap.send(link, mavlink.MAVLink_timesync_message(int(ap.t_s * 1e6) * 1000, msg.ts1))
    elif kind == "SYSTEM_TIME":
        # Only a lockstep driver uses it: "advance simulated time to time_boot_ms".
        if link == 0 and msg.time_boot_ms / 1000.0 > ap.t_s:
            ap.clock_requests.append(msg.time_boot_ms / 1000.0)
    elif kind == "PARAM_REQUEST_LIST":
        if _for_me(ap, msg.target_system, msg.target_component):
            for i in range(len(params.SPECS)):
                ap.send(link, params.param_value_msg(i, ap.params))
    elif kind == "PARAM_REQUEST_READ":
        if _for_me(ap, msg.target_system, msg.target_component):
            index = _param_index(msg.param_id, msg.param_index)
            if index is not None:
                ap.send(link, params.param_value_msg(index, ap.params))
    elif kind == "PARAM_SET":
        if _for_me(ap, msg.target_system, msg.target_component):
            index = _param_index(msg.param_id, -1)
            if index is not None:
                spec = params.SPECS[index]
                value = params.decode(spec, msg.param_value, msg.param_type)
                if value is None:
                    ap.links[link].counters.invalid += 1
                else:
                    ap.params[spec.name] = value
                # Answered with the (possibly unchanged) value, as PX4 does.
                ap.send(link, params.param_value_msg(index, ap.params))
    # Everything else (heartbeats of clients, messages PX4 would ignore) is ignored.


def _param_index(param_id: Any, index: int) -> int | None:
    name = param_id.decode("ascii", "replace") if isinstance(param_id, bytes) else str(param_id)
    name = name.rstrip("\x00")
    if index >= 0 and not name:
        return index if index < len(params.SPECS) else None
    spec = params.BY_NAME.get(name)
    return None if spec is None else params.SPECS.index(spec)


def _ack(ap: Autopilot, link: int, msg: Any, command: int, result: int) -> None:
    ap.send(link, mavlink.MAVLink_command_ack_message(
        command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))


def _command(ap: Autopilot, link: int, msg: Any, command: int, p: tuple[float, ...]) -> None:
    follow_up: list[Any] = []
    if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        result = _arm_disarm(ap, p[0], p[1])
    elif command == mavlink.MAV_CMD_DO_SET_MODE:
        result = _set_mode(ap, p[0], p[1], p[2])
    elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
        alt = p[6] - ap.cfg.home.alt_amsl_m if math.isfinite(p[6]) else math.nan
        if math.isfinite(alt) and alt > 0.5 and ap.mode != Mode.TAKEOFF:
            ap.params["MIS_TAKEOFF_ALT"] = min(alt, 80.0)
        result = _enter(ap, Mode.TAKEOFF, "NAV_TAKEOFF")
    elif command == mavlink.MAV_CMD_NAV_LAND:
        result = _enter(ap, Mode.LAND, "NAV_LAND")
    elif command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        result = _enter(ap, Mode.RTL, "NAV_RETURN_TO_LAUNCH")
    elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        result = _set_interval(ap, link, p[0], p[1])
    elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
        result, follow_up = _request(ap, p[0])
    elif command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        result, follow_up = ACCEPTED, [telemetry.autopilot_version()]
    elif command == mavlink.MAV_CMD_GET_HOME_POSITION:
        result, follow_up = ACCEPTED, [telemetry.home_position(ap.cfg.home, ap.t_s)]
    else:
        result = UNSUPPORTED
    _ack(ap, link, msg, command, result)
    for m in follow_up:  # after the ACK, as PX4 answers REQUEST_MESSAGE
        ap.send(link, m)


def _arm_disarm(ap: Autopilot, p1: float, p2: float) -> int:
    if not math.isfinite(p1) or p1 not in (0.0, 1.0):
        return DENIED
    forced = math.isfinite(p2) and int(p2) == FORCE_MAGIC
    if p1 == 1.0:
        if ap.armed:
            return ACCEPTED
        if not ap.vehicle.on_ground and not forced:
            return TEMPORARILY_REJECTED
        if ap.mode == Mode.OFFBOARD and not ap.offboard_alive():
            return TEMPORARILY_REJECTED
        ap.set_armed(True, "COMPONENT_ARM_DISARM")
        return ACCEPTED
    if not ap.armed:
        return ACCEPTED
    if not ap.vehicle.on_ground and not forced:
        return TEMPORARILY_REJECTED  # PX4: "Disarming denied: not landed"
    ap.set_armed(False, "COMPONENT_ARM_DISARM" + (" forced" if forced else ""))
    return ACCEPTED


def _set_mode(ap: Autopilot, p1: float, p2: float, p3: float) -> int:
    """DO_SET_MODE: param1 bit 0 (custom mode enabled), param2 main mode, param3 sub mode."""
    if not math.isfinite(p1) or not (int(p1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        return DENIED
    if not math.isfinite(p2) or p2 != int(p2):
        return DENIED
    main = int(p2)
    sub = int(p3) if math.isfinite(p3) and p3 == int(p3) else 0
    if main in MANUAL_MAINS:
        return TEMPORARILY_REJECTED  # no RC: PX4 will not enter a manual mode
    if main == 4 and sub in (1, 4):
        return TEMPORARILY_REJECTED  # AUTO.READY / AUTO.MISSION: no mission
    mode = mode_from_command(main, sub)
    if mode is None:
        return DENIED
    return _enter(ap, mode, "DO_SET_MODE")


def _enter(ap: Autopilot, mode: Mode, why: str) -> int:
    if mode == ap.mode:
        return ACCEPTED
    if mode == Mode.OFFBOARD and not ap.offboard_alive():
        return TEMPORARILY_REJECTED  # PX4 needs a live setpoint stream to enter OFFBOARD
    ap.set_mode(mode, why)
    return ACCEPTED


def _set_interval(ap: Autopilot, link: int, p1: float, p2: float) -> int:
    if not math.isfinite(p1) or not math.isfinite(p2):
        return DENIED
    name = telemetry.STREAM_BY_ID.get(int(p1))
    if name is None:
        return UNSUPPORTED
    ap.links[link].scheduler.set_interval_us(name, p2, ap.t_s)
    return ACCEPTED


def _request(ap: Autopilot, p1: float) -> tuple[int, list[Any]]:
    if not math.isfinite(p1):
        return DENIED, []
    msg_id = int(p1)
    if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return ACCEPTED, [telemetry.autopilot_version()]
    name = telemetry.STREAM_BY_ID.get(msg_id)
    if name is None or name in telemetry.SILENT_STREAMS:
        return UNSUPPORTED, []
    return ACCEPTED, [ap.stream_msg(name)]
