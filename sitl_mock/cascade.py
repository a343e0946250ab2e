"""PX4-like multicopter cascade: P on position, PID on velocity, P on attitude -> body rates.

Built as PX4's ``mc_pos_control`` (``PositionControl``: ``_positionControl``,
``_velocityControl``, ``_accelerationControl``, ``thrustToAttitude``) and ``mc_att_control``
(``AttitudeControl``) are, with the gains of :class:`~sitl_mock.config.CascadeConfig`; the rate
loop itself is the vehicle's first-order response (``sitl_mock.vehicle``).  The autopilot flies
HOLD, TAKEOFF, LAND, RTL, the failsafes and OFFBOARD position setpoints with it.

Pure: ``update(cfg, mem, sp, p, v, r, dt_s)`` returns the commands and the next controller memory.
A NaN in a position setpoint component means "not controlled": the velocity setpoint of that axis
is then the feed-forward alone (as PX4's NaN convention).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sitl_mock.config import CascadeConfig
from sitl_mock.dynamics import Mat3, Vec3

G_M_S2 = 9.81
NAN = float("nan")


class Setpoint(NamedTuple):
    p_ned_m: Vec3 = (NAN, NAN, NAN)  # NaN component: velocity control on that axis
    v_ff_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    vz_max_up_m_s: float = NAN  # NaN: the configured limit
    v_xy_max_m_s: float = NAN


class Memory(NamedTuple):
    vel_int_ned: Vec3 = (0.0, 0.0, 0.0)  # integral of the velocity error, times the I gain
    v_prev_ned_m_s: Vec3 = (0.0, 0.0, 0.0)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else min(x, hi)


def velocity_setpoint(cfg: CascadeConfig, sp: Setpoint, p: Vec3) -> Vec3:
    """P on position plus feed-forward, limited as PX4 limits it (xy norm, z up/down)."""
    gains = (cfg.mpc_xy_p, cfg.mpc_xy_p, cfg.mpc_z_p)
    vel = [0.0, 0.0, 0.0]
    for i in range(3):
        target = sp.p_ned_m[i]
        vel[i] = sp.v_ff_ned_m_s[i] + (0.0 if math.isnan(target) else gains[i] * (target - p[i]))
    vxy_max = cfg.mpc_xy_vel_max_m_s if math.isnan(sp.v_xy_max_m_s) else sp.v_xy_max_m_s
    nxy = math.hypot(vel[0], vel[1])
    if nxy > vxy_max:
        vel[0] *= vxy_max / nxy
        vel[1] *= vxy_max / nxy
    up = cfg.mpc_z_vel_max_up_m_s if math.isnan(sp.vz_max_up_m_s) else sp.vz_max_up_m_s
    vel[2] = _clamp(vel[2], -up, cfg.mpc_z_vel_max_dn_m_s)
    return (vel[0], vel[1], vel[2])


def attitude_from_thrust(body_z: Vec3, yaw_rad: float) -> Mat3:
    """R_sp with third column ``body_z`` and heading ``yaw_rad`` (PX4 ``bodyzToAttitude``)."""
    ycx, ycy = -math.sin(yaw_rad), math.cos(yaw_rad)
    zx, zy, zz = body_z
    # body_x = y_C x body_z
    bx = (ycy * zz, -ycx * zz, ycx * zy - ycy * zx)
    n = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2) or 1.0
    bx = (bx[0] / n, bx[1] / n, bx[2] / n)
    by = (zy * bx[2] - zz * bx[1], zz * bx[0] - zx * bx[2], zx * bx[1] - zy * bx[0])
    return (bx[0], by[0], zx, bx[1], by[1], zy, bx[2], by[2], zz)


def attitude_rates(cfg: CascadeConfig, r: Mat3, r_sp: Mat3) -> Vec3:
    """P on the attitude error: body rates (FRD, rad/s) from the error quaternion of R^T R_sp."""
    e = [sum(r[3 * k + i] * r_sp[3 * k + j] for k in range(3)) for i in range(3) for j in range(3)]
    tr = e[0] + e[4] + e[8]
    w = math.sqrt(max(0.0, 1.0 + tr)) / 2.0
    if w > 1e-6:
        x, y, z = (e[7] - e[5]) / (4 * w), (e[2] - e[6]) / (4 * w), (e[3] - e[1]) / (4 * w)
    else:  # 180 degree error: any axis; take the largest diagonal
        x = math.sqrt(max(0.0, 1 + e[0] - e[4] - e[8])) / 2
        y = math.sqrt(max(0.0, 1 - e[0] + e[4] - e[8])) / 2
        z = math.sqrt(max(0.0, 1 - e[0] - e[4] + e[8])) / 2
    s = 2.0 if w >= 0.0 else -2.0
    return (s * x * cfg.mc_roll_p, s * y * cfg.mc_pitch_p, s * z * cfg.mc_yaw_p)


def update(
    cfg: CascadeConfig, mem: Memory, sp: Setpoint, p: Vec3, v: Vec3, r: Mat3, dt_s: float,
) -> tuple[float, Vec3, Memory]:
    """One cascade step: (thrust_norm, omega_cmd_frd_rad_s, next memory)."""
    vel_sp = velocity_setpoint(cfg, sp, p)
    kp = (cfg.mpc_xy_vel_p_acc, cfg.mpc_xy_vel_p_acc, cfg.mpc_z_vel_p_acc)
    ki = (cfg.mpc_xy_vel_i_acc, cfg.mpc_xy_vel_i_acc, cfg.mpc_z_vel_i_acc)
    kd = (cfg.mpc_xy_vel_d_acc, cfg.mpc_xy_vel_d_acc, cfg.mpc_z_vel_d_acc)
    acc = [0.0, 0.0, 0.0]
    integ = list(mem.vel_int_ned)
    for i in range(3):
        err = vel_sp[i] - v[i]
        v_dot = (v[i] - mem.v_prev_ned_m_s[i]) / dt_s
        acc[i] = kp[i] * err + integ[i] - kd[i] * v_dot
        integ[i] = _clamp(integ[i] + ki[i] * err * dt_s, -G_M_S2 / 2, G_M_S2 / 2)
    # Thrust direction (PX4 _accelerationControl): body_z from (-a_x, -a_y, g), tilt limited.
    bz = [-acc[0], -acc[1], G_M_S2]
    n = math.sqrt(bz[0] ** 2 + bz[1] ** 2 + bz[2] ** 2)
    bz = [bz[0] / n, bz[1] / n, bz[2] / n]
    tilt_max = math.radians(cfg.mpc_tiltmax_air_deg)
    if bz[2] < math.cos(tilt_max):
        h = math.hypot(bz[0], bz[1])
        bz = [bz[0] / h * math.sin(tilt_max), bz[1] / h * math.sin(tilt_max), math.cos(tilt_max)]
    hover = cfg.mpc_thr_hover
    collective = (acc[2] * hover / G_M_S2 - hover) / bz[2]  # negative = upward
    thrust_norm = _clamp(-collective, 0.0, 1.0)
    r_sp = attitude_from_thrust((bz[0], bz[1], bz[2]), sp.yaw_rad)
    omega = attitude_rates(cfg, r, r_sp)
    return thrust_norm, omega, Memory((integ[0], integ[1], integ[2]), v)
