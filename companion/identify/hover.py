"""A plain, slow hover law for the identification flight (pure: state in, command out, dt in).

Why not the paper's controller: it has to hold a vehicle whose loop delay and lag are not known
yet, and with ~50 ms of delay and ~60-100 ms of lag (PX4 + SIH, issue 12) the paper's loop, fast
filters (17), (31) and disturbance observer (27) saturate the rates and tip it over (measured
here with Table II and with K_1 x 0.5, K_eta x 0.1, on PX4 and on a mock with 40 ms + 60 ms).
This law is the cascade PX4's own multicopter controller flies, with low gains chosen for
margin, not performance:

* horizontally a cascade: position error -> velocity setpoint (P, bounded) -> desired
  acceleration (P), bounded to ``tilt_max_rad``; vertically PID on position and velocity (the
  integral finds the hover thrust);
* desired force f = m_o (a_d - g e3) (NED) -> desired thrust axis r3d = -f / |f| and thrust
  T = -f . r3 (the component along the current body z axis, as (5) of the paper);
* attitude: body rates k_att R^T (r3 x r3d) for roll and pitch (rotating the body z axis
  towards r3d), a proportional yaw law for the third.

Margins for an unknown loop: with k_att = 4 /s the attitude loop crosses over near 4 rad/s,
where 50 ms of delay and a 60 ms lag cost about 25 deg of phase (about 50 deg of margin left);
the velocity loop (1.2 rad/s) and the position loop (0.4 rad/s) sit a factor 3 below each other.
The whole horizontal loop is only conditionally stable (a chain of three integrators): its gain
may drop 10x (tilt bound, rate saturation) before it loses stability; with the first gains
tried here (position 1 /s^2, velocity 1.6 /s, attitude 2.5 /s: 4x) a PX4 SIH hover ran into a
slow growing oscillation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class HoverGains:
    """Gains of the hover law (SI units)."""

    kx_xy_1_s: float = 0.4  # horizontal position error -> velocity setpoint, 1/s
    kv_xy_1_s: float = 1.2  # horizontal velocity error -> acceleration, 1/s
    v_max_xy_m_s: float = 1.0  # bound of the horizontal velocity setpoint, m/s
    kp_z_1_s2: float = 2.0  # vertical position -> acceleration, 1/s^2
    kd_z_1_s: float = 2.6  # vertical velocity -> acceleration, 1/s
    ki_z_1_s3: float = 1.0  # vertical integral -> acceleration, 1/s^3
    i_max_m_s2: float = 4.0  # bound of the integral's acceleration, m/s^2
    tilt_max_rad: float = 0.26  # bound of the commanded tilt (15 deg), rad
    k_att_1_s: float = 4.0  # attitude error -> body rate, 1/s
    k_yaw_1_s: float = 1.0  # yaw error -> yaw rate, 1/s
    rate_max_rad_s: float = 1.5  # bound of the law's own body rates, rad/s


class HoverState(NamedTuple):
    """The law's memory: the vertical integral (acceleration, m/s^2, NED down)."""

    i_z_m_s2: float = 0.0


def _clamp(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def hover_step(g: HoverGains, s: HoverState, m_o_kg: float, g_m_s2: float, p_ned_m: Vec3,
               v_ned_m_s: Vec3, r_body_to_ned: Mat3, p_ref_ned_m: Vec3, v_ref_ned_m_s: Vec3,
               yaw_ref_rad: float, dt_s: float, integrate: bool = True,
               ) -> tuple[HoverState, Vec3, float]:
    """One step: (new state, body rates FRD rad/s, thrust N).  ``integrate`` False holds the
    integral (on the ground, where the ground's reaction is no hover-thrust error)."""
    e = [p_ned_m[i] - p_ref_ned_m[i] for i in range(3)]
    ev = [v_ned_m_s[i] - v_ref_ned_m_s[i] for i in range(3)]
    i_z = s.i_z_m_s2
    if integrate and dt_s > 0.0:
        i_z = _clamp(i_z - g.ki_z_1_s3 * e[2] * dt_s, g.i_max_m_s2)
    vx = v_ref_ned_m_s[0] - g.kx_xy_1_s * e[0]  # velocity setpoint, bounded
    vy = v_ref_ned_m_s[1] - g.kx_xy_1_s * e[1]
    vn = math.hypot(vx, vy)
    if vn > g.v_max_xy_m_s:
        vx, vy = vx * g.v_max_xy_m_s / vn, vy * g.v_max_xy_m_s / vn
    ax = -g.kv_xy_1_s * (v_ned_m_s[0] - vx)
    ay = -g.kv_xy_1_s * (v_ned_m_s[1] - vy)
    az = -g.kp_z_1_s2 * e[2] - g.kd_z_1_s * ev[2] + i_z
    az = min(az, 0.7 * g_m_s2)  # never ask for less than 30 % of the weight
    lift = g_m_s2 - az  # upward specific force asked for, m/s^2 (> 0)
    h = math.hypot(ax, ay)
    h_max = lift * math.tan(g.tilt_max_rad)
    if h > h_max:
        ax, ay = ax * h_max / h, ay * h_max / h
    f = (m_o_kg * ax, m_o_kg * ay, m_o_kg * (az - g_m_s2))  # desired force, N (NED)
    f_norm = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    r = r_body_to_ned
    r3 = (r[2], r[5], r[8])
    rd = (-f[0] / f_norm, -f[1] / f_norm, -f[2] / f_norm)
    thrust_n = max(-(f[0] * r3[0] + f[1] * r3[1] + f[2] * r3[2]), 0.0)
    # world rotation axis r3 x r3d, to body axes: R^T (r3 x r3d)
    cx = r3[1] * rd[2] - r3[2] * rd[1]
    cy = r3[2] * rd[0] - r3[0] * rd[2]
    cz = r3[0] * rd[1] - r3[1] * rd[0]
    wx = g.k_att_1_s * (r[0] * cx + r[3] * cy + r[6] * cz)
    wy = g.k_att_1_s * (r[1] * cx + r[4] * cy + r[7] * cz)
    yaw_err = (yaw_ref_rad - math.atan2(r[3], r[0]) + math.pi) % (2.0 * math.pi) - math.pi
    wz = g.k_yaw_1_s * yaw_err
    lim = g.rate_max_rad_s
    return HoverState(i_z), (_clamp(wx, lim), _clamp(wy, lim), _clamp(wz, lim)), thrust_n
