"""PX4's body-rate loop on an SIH quadrotor, for the mock (``[vehicle] rate_loop = "px4"``).

From outside PX4 + SIH look like a delay and a first-order lag (``rate_loop = "first_order"``
models just that), but the loop inside is second order and saturates: PX4's rate controller
(``RateControl::update``: PID on the rate error, the integrator weighed down at large errors and
limited) outputs a normalized torque; the allocator (``ControlAllocationPseudoInverse``, roll and
pitch columns normalized to 1/sqrt(2) per motor on a quad X, yaw to 1; MC_AIRMODE = 0 sequential
desaturation) turns it into motor commands ``thrust +- a``; SIH lags every motor by
SIH_T_TAU and turns the differential into angular acceleration (4 L T_max / I per unit ``a``),
damped by SIH_KDW.  Per axis, in normalized torque ``tau`` and differential motor command ``a``::

    e = omega_sp - omega
    tau = P e + I_int - D alpha_f          (alpha_f: the angular acceleration, 20 Hz low-pass)
    I_int += I e dt (1 - (e / 400 deg/s)^2), |I_int| <= rate_i_limit
    a_cmd = torque_to_motor tau  ->  allocation (sitl_mock.vehicle.allocate)
    a <- a + (1 - e^{-dt/T}) (a_cmd - a)   (motor lag T = thrust_tau_s, thrust the same)
    omega_dot = accel a - damping omega

Pure: :func:`step` returns the next rates, thrust and loop memory.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sitl_mock.config import VehicleConfig
from sitl_mock.dynamics import Vec3

DTERM_CUTOFF_HZ = 20.0  # IMU_DGYRO_CUTOFF: low-pass of the angular acceleration of the D term
I_FACTOR_RATE_RAD_S = math.radians(400.0)  # PX4 weighs the integration down as (e / this)^2


class Loop(NamedTuple):
    """Memory of the rate loop between steps."""

    integral: Vec3 = (0.0, 0.0, 0.0)  # I_int, normalized torque
    motor_diff: Vec3 = (0.0, 0.0, 0.0)  # a reached by the lagged motors (roll, pitch, yaw)
    alpha_filt: Vec3 = (0.0, 0.0, 0.0)  # low-passed angular acceleration, rad/s^2


def allocate(t: float, a: Vec3) -> tuple[float, Vec3]:
    """Motor commands ``t +- a`` within [0, 1], as PX4's allocator with MC_AIRMODE = 0 makes them
    (``mixAirmodeDisabled``): thrust lowered to make room at the top (never raised), roll/pitch
    scaled to fit, then yaw within what is left, 15 % over the top allowed (``mixYaw``), thrust
    lowered again for it.  Returns (thrust, (a_roll, a_pitch, a_yaw))."""
    a_rp = abs(a[0]) + abs(a[1])
    s = 1.0 if a_rp <= 0.0 else min(1.0, t / a_rp, 0.5 / a_rp)
    a_rp *= s
    t = min(t, 1.0 - a_rp)
    room = max(0.0, min(t - a_rp, 1.15 - t - a_rp))
    a_y = min(room, max(-room, a[2]))
    return min(t, 1.0 - a_rp - abs(a_y)), (s * a[0], s * a[1], a_y)


def step(vcfg: VehicleConfig, loop: Loop, omega: Vec3, omega_sp: Vec3, thrust_cmd_norm: float,
         thrust_norm: float, dt_s: float) -> tuple[Vec3, float, Loop]:
    """One step of ``dt_s``: (rates reached, thrust reached (normalized), next memory)."""
    p = (vcfg.rate_p_roll_pitch, vcfg.rate_p_roll_pitch, vcfg.rate_p_yaw)
    i = (vcfg.rate_i_roll_pitch, vcfg.rate_i_roll_pitch, vcfg.rate_i_yaw)
    d = (vcfg.rate_d_roll_pitch, vcfg.rate_d_roll_pitch, 0.0)
    gain = (vcfg.torque_to_motor_roll_pitch, vcfg.torque_to_motor_roll_pitch,
            vcfg.torque_to_motor_yaw)
    accel = (vcfg.roll_pitch_accel_rad_s2, vcfg.roll_pitch_accel_rad_s2, vcfg.yaw_accel_rad_s2)
    lim = vcfg.rate_i_limit
    a_cmd = [0.0, 0.0, 0.0]
    integ = [0.0, 0.0, 0.0]
    for k in range(3):
        e = omega_sp[k] - omega[k]
        a_cmd[k] = gain[k] * (p[k] * e + loop.integral[k] - d[k] * loop.alpha_filt[k])
        factor = max(0.0, 1.0 - (e / I_FACTOR_RATE_RAD_S) ** 2)
        integ[k] = max(-lim, min(lim, loop.integral[k] + factor * i[k] * e * dt_s))
    t_alloc, a_alloc = allocate(min(1.0, max(0.0, thrust_cmd_norm)), (a_cmd[0], a_cmd[1],
                                                                      a_cmd[2]))
    lag = 1.0 - math.exp(-dt_s / vcfg.thrust_tau_s) if vcfg.thrust_tau_s > 0.0 else 1.0
    thrust = thrust_norm + lag * (t_alloc - thrust_norm)
    diff = tuple(loop.motor_diff[k] + lag * (a_alloc[k] - loop.motor_diff[k]) for k in range(3))
    damping = vcfg.angular_damping_1_s
    alpha = [accel[k] * diff[k] - damping * omega[k] for k in range(3)]
    new_omega = (omega[0] + alpha[0] * dt_s, omega[1] + alpha[1] * dt_s,
                 omega[2] + alpha[2] * dt_s)
    f = 1.0 - math.exp(-2.0 * math.pi * DTERM_CUTOFF_HZ * dt_s)
    alpha_filt = tuple(loop.alpha_filt[k] + f * (alpha[k] - loop.alpha_filt[k]) for k in range(3))
    return new_omega, thrust, Loop((integ[0], integ[1], integ[2]), diff,  # type: ignore[arg-type]
                                   alpha_filt)  # type: ignore[arg-type]
