"""Offboard setpoints as PX4 takes them: SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED.

Every *accepted* setpoint refreshes the offboard liveness (COM_OF_LOSS_T is measured from the
last one), whatever the mode; it is applied only in OFFBOARD, and held between messages.  A
setpoint with NaN/inf in a used field, a non-unit quaternion, an unsupported frame or
THROTTLE_IGNORE (type_mask bit 64: no thrust, so PX4 cannot fly it) is rejected and does not
count.  Thrust is normalized 0..1 (clamped); the vehicle turns it into newtons by
``thrust_max_n`` (``sitl_mock.vehicle``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.cascade import NAN, Setpoint
from sitl_mock.dynamics import IDENTITY, Mat3, Vec3
from sitl_mock.telemetry import rotation_from_quaternion

ROLL_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # 1
PITCH_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE  # 2
YAW_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE  # 4
THROTTLE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64
ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128

POS_IGNORE = 0b111
VEL_IGNORE = 0b111000
ACC_IGNORE = 0b111000000
YAW_IGNORE = 1024


@dataclass(slots=True)
class OffboardInput:
    """The last accepted offboard setpoint and when it arrived (simulated seconds)."""

    last_t_s: float = -math.inf
    kind: str = ""  # "rates", "attitude" or "position" ("" before the first)
    thrust_norm: float = 0.0
    omega_frd_rad_s: Vec3 = (0.0, 0.0, 0.0)
    r_sp: Mat3 = IDENTITY
    setpoint: Setpoint = field(default_factory=Setpoint)


MAX_RATE_RAD_S = 100.0  # beyond this a body rate is garbage, not a command
MAX_POSITION_M = 1e5  # beyond this a local position is garbage (as the companion refuses it)
MAX_SPEED_M_S = 100.0


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _within(limit: float, *xs: float) -> bool:
    return all(abs(x) <= limit for x in xs)


def accept_attitude_target(inp: OffboardInput, msg: Any, t_s: float) -> str | None:
    """Store a SET_ATTITUDE_TARGET; return None if accepted, else the reason it was not."""
    mask = msg.type_mask
    if mask & THROTTLE_IGNORE:
        return "throttle ignored"
    if not _finite(msg.thrust):
        return "thrust not finite"
    thrust = min(1.0, max(0.0, float(msg.thrust)))
    if mask & ATTITUDE_IGNORE:
        rates = (
            0.0 if mask & ROLL_RATE_IGNORE else float(msg.body_roll_rate),
            0.0 if mask & PITCH_RATE_IGNORE else float(msg.body_pitch_rate),
            0.0 if mask & YAW_RATE_IGNORE else float(msg.body_yaw_rate),
        )
        if not _finite(*rates):
            return "body rate not finite"
        if not _within(MAX_RATE_RAD_S, *rates):
            return "body rate absurd"
        inp.kind, inp.omega_frd_rad_s = "rates", rates
    else:
        q = [float(x) for x in msg.q]
        if not _finite(*q):
            return "quaternion not finite"
        n = math.sqrt(sum(x * x for x in q))
        if abs(n - 1.0) > 0.1:
            return "quaternion not unit"
        inp.kind = "attitude"
        inp.r_sp = rotation_from_quaternion((q[0] / n, q[1] / n, q[2] / n, q[3] / n))
    inp.thrust_norm = thrust
    inp.last_t_s = t_s
    return None


def accept_position_target(
    inp: OffboardInput, msg: Any, t_s: float, current_yaw_rad: float,
) -> str | None:
    """Store a SET_POSITION_TARGET_LOCAL_NED (position and/or velocity, MAV_FRAME_LOCAL_NED)."""
    if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
        return "unsupported frame"
    mask = msg.type_mask
    use_pos = (mask & POS_IGNORE) == 0
    use_vel = (mask & VEL_IGNORE) == 0
    if (mask & POS_IGNORE) not in (0, POS_IGNORE) or (mask & VEL_IGNORE) not in (0, VEL_IGNORE):
        return "partial position/velocity mask"
    if not use_pos and not use_vel:
        return "neither position nor velocity"
    p = (float(msg.x), float(msg.y), float(msg.z)) if use_pos else (NAN, NAN, NAN)
    v = (float(msg.vx), float(msg.vy), float(msg.vz)) if use_vel else (0.0, 0.0, 0.0)
    if use_pos and not _finite(*p) or use_vel and not _finite(*v):
        return "position or velocity not finite"
    if use_pos and not _within(MAX_POSITION_M, *p) or use_vel and not _within(MAX_SPEED_M_S, *v):
        return "position or velocity absurd"
    yaw = current_yaw_rad
    if not mask & YAW_IGNORE:
        if not _finite(msg.yaw):
            return "yaw not finite"
        yaw = float(msg.yaw)
    inp.kind = "position"
    inp.setpoint = Setpoint(p, v, yaw)
    inp.last_t_s = t_s
    return None
