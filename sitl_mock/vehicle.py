"""What a real multicopter adds around the rigid body of ``dynamics`` (model (1)-(2)).

The companion commands normalized thrust and body rates, as PX4's offboard interface takes them;
a real vehicle then

* turns normalized thrust into newtons through ``T = thrust_norm * thrust_max_n`` (clamped to
  [0, 1] first, as PX4 clamps ``thrust``; linear, as PX4 SIH's quadrotor with THR_MDL_FAC = 0),
  reached through the motors' first-order lag ``T_dot = (T_cmd - T) / thrust_tau_s`` (0: at once),
* reaches the commanded rates through its own rate loop, modelled as a pure delay
  ``rate_delay_s`` (the command of ``rate_delay_s`` ago is the one in effect) followed by a
  first-order lag ``omega_dot = (omega_cmd - omega) / rate_tau_s``, with the command clamped to
  the rate limits,
* or, with ``rate_loop = "px4"``, reaches them through PX4's own rate PID, allocation, motor lag
  and inertia (``sitl_mock.rateloop``: second order, saturating, as PX4 + SIH are inside),
* has motors that can only do so much (``roll_pitch_accel_rad_s2`` > 0): the rate loop's
  angular acceleration needs a differential motor command ``a`` (motors at ``thrust +- a``,
  each in [0, 1]), as PX4's allocator with MC_AIRMODE = 0 grants it: thrust is lowered to make
  room at the top, never raised at the bottom, then roll/pitch are scaled down to fit, and yaw
  gets what is left; so at low thrust the vehicle cannot stop a rotation (as PX4 + SIH),
* stands on the ground: it cannot sink below ``z = 0`` (home altitude), sits level with zero
  velocity while the thrust cannot lift it, and lifts off when it can.

Each feature is a field of :class:`~sitl_mock.config.VehicleConfig` (0 / off in the default
vehicle, which answers at once but for its 20 ms rate lag); the linear drag ``drag_n_per_m_s``
is a term of (1b) in ``dynamics``, so the in-process simulation and the mock share the same plant.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sitl_mock import rateloop
from sitl_mock.config import VehicleConfig
from sitl_mock.dynamics import Mat3, PlantParams, PlantState, Vec3, acceleration, initial_state
from sitl_mock.dynamics import step as plant_step

GROUND_Z_M = 0.0  # NED down of the ground (home altitude)


class VehicleState(NamedTuple):
    plant: PlantState
    omega_frd_rad_s: Vec3  # body rates actually reached by the rate loop
    thrust_n: float  # thrust applied during the last step (the motors' lag state)
    on_ground: bool  # in ground contact
    rate_cmd_frd_rad_s: Vec3 = (0.0, 0.0, 0.0)  # command in effect after rate_delay_s
    rate_queue: tuple[tuple[float, Vec3], ...] = ()  # pending (due time s, command), oldest first
    loop: rateloop.Loop = rateloop.Loop()  # memory of the PX4 rate loop (rate_loop = "px4")


def initial_vehicle_state(t_s: float = 0.0) -> VehicleState:
    """At rest on the ground at home, level, facing north."""
    return VehicleState(initial_state(t_s=t_s), (0.0, 0.0, 0.0), 0.0, True)


def level(r: Mat3) -> Mat3:
    """Yaw-only rotation with the heading of ``r`` (how a vehicle stands on the ground)."""
    yaw = math.atan2(r[3], r[0])
    c, s = math.cos(yaw), math.sin(yaw)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else min(x, hi)


def step(
    vcfg: VehicleConfig,
    params: PlantParams,
    state: VehicleState,
    thrust_norm: float,
    omega_cmd_frd_rad_s: Vec3,
    dt_s: float,
    rng: np.random.Generator,
) -> VehicleState:
    """Advance the vehicle by ``dt_s`` under normalized thrust and commanded body rates (FRD).

    The command given for the step that starts at ``t`` reaches the rate loop in the step that
    starts at ``t + rate_delay_s`` (to the physics step: a delay is exact when it is a multiple
    of ``dt_s``)."""
    thrust_n = _clamp(thrust_norm, 0.0, 1.0) * vcfg.thrust_max_n
    px4 = vcfg.rate_loop == "px4"
    if vcfg.thrust_tau_s > 0.0 and not px4:
        thrust_n = state.thrust_n + (1.0 - math.exp(-dt_s / vcfg.thrust_tau_s)) * (
            thrust_n - state.thrust_n)
    lim_rp, lim_y = vcfg.rate_max_roll_pitch_rad_s, vcfg.rate_max_yaw_rad_s
    cmd = (
        _clamp(omega_cmd_frd_rad_s[0], -lim_rp, lim_rp),
        _clamp(omega_cmd_frd_rad_s[1], -lim_rp, lim_rp),
        _clamp(omega_cmd_frd_rad_s[2], -lim_y, lim_y),
    )
    queue = state.rate_queue
    if vcfg.rate_delay_s > 0.0:
        cmd, queue = _delayed(cmd, state.rate_cmd_frd_rad_s, queue, state.plant.t_s,
                              vcfg.rate_delay_s)
    loop = state.loop
    if px4:
        omega, t_norm, loop = rateloop.step(vcfg, loop, state.omega_frd_rad_s, cmd,
                                            thrust_norm, state.thrust_n / vcfg.thrust_max_n, dt_s)
        thrust_n = t_norm * vcfg.thrust_max_n
    elif vcfg.rate_tau_s > 0.0:
        a = 1.0 - math.exp(-dt_s / vcfg.rate_tau_s)
        w = state.omega_frd_rad_s
        omega = (w[0] + a * (cmd[0] - w[0]), w[1] + a * (cmd[1] - w[1]), w[2] + a * (cmd[2] - w[2]))
    else:
        omega = cmd
    if vcfg.roll_pitch_accel_rad_s2 > 0.0 and not px4:
        omega, thrust_n = _motor_limits(vcfg, state.omega_frd_rad_s, omega, thrust_n, dt_s)
    plant = state.plant
    if not vcfg.ground_contact:
        return VehicleState(plant_step(params, plant, thrust_n, omega, dt_s, rng), omega,
                            thrust_n, False, cmd, queue, loop)
    if state.on_ground and acceleration(params, plant, thrust_n)[2] >= 0.0:
        # Standing: the ground takes the weight; only yaw can turn; disturbance still evolves.
        omega = (0.0, 0.0, omega[2])
        nxt = plant_step(params, plant, thrust_n, omega, dt_s, rng)
        nxt = nxt._replace(
            p_ned_m=(plant.p_ned_m[0], plant.p_ned_m[1], GROUND_Z_M),
            v_ned_m_s=(0.0, 0.0, 0.0), r_body_to_ned=level(nxt.r_body_to_ned),
        )
        return VehicleState(nxt, omega, thrust_n, True, cmd, queue, rateloop.Loop())
    nxt = plant_step(params, plant, thrust_n, omega, dt_s, rng)
    if nxt.p_ned_m[2] > GROUND_Z_M:  # touchdown (or a fall): stop on the ground
        nxt = nxt._replace(
            p_ned_m=(nxt.p_ned_m[0], nxt.p_ned_m[1], GROUND_Z_M), v_ned_m_s=(0.0, 0.0, 0.0),
            r_body_to_ned=level(nxt.r_body_to_ned),
        )
        return VehicleState(nxt, (0.0, 0.0, omega[2]), thrust_n, True, cmd, queue,
                            rateloop.Loop())
    return VehicleState(nxt, omega, thrust_n, False, cmd, queue, loop)


def _delayed(
    cmd: Vec3, applied: Vec3, queue: tuple[tuple[float, Vec3], ...], t_s: float, delay_s: float,
) -> tuple[Vec3, tuple[tuple[float, Vec3], ...]]:
    """Pure delay line: queue ``cmd`` (when it differs from the last one queued) for
    ``t_s + delay_s``; return (the command in effect at ``t_s``, the pending queue)."""
    last = queue[-1][1] if queue else applied
    if cmd != last:
        queue = queue + ((t_s + delay_s, cmd),)
    while queue and queue[0][0] <= t_s + 1e-9:
        applied = queue[0][1]
        queue = queue[1:]
    return applied, queue


def _motor_limits(vcfg: VehicleConfig, w: Vec3, omega: Vec3, thrust_n: float,
                  dt_s: float) -> tuple[Vec3, float]:
    """The rates and thrust the motors can deliver over ``dt_s`` (PX4 allocation, no airmode).

    ``omega`` is what the rate loop asks for after ``dt_s`` from ``w``; its angular acceleration
    needs ``a = alpha / roll_pitch_accel_rad_s2`` per axis, and an X quadrotor's motors sit at
    ``thrust +- |a_roll| +- |a_pitch|`` (+- a_yaw)."""
    k_rp, k_y = vcfg.roll_pitch_accel_rad_s2, vcfg.yaw_accel_rad_s2
    want = ((omega[0] - w[0]) / (dt_s * k_rp), (omega[1] - w[1]) / (dt_s * k_rp),
            (omega[2] - w[2]) / (dt_s * k_y) if k_y > 0.0 else 0.0)
    t, a = rateloop.allocate(thrust_n / vcfg.thrust_max_n, want)
    yaw = w[2] + a[2] * k_y * dt_s if k_y > 0.0 else omega[2]
    return ((w[0] + a[0] * k_rp * dt_s, w[1] + a[1] * k_rp * dt_s, yaw),
            t * vcfg.thrust_max_n)
