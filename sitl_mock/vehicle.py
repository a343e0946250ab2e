"""What a real multicopter adds around the rigid body of ``dynamics`` (model (1)-(2)).

The companion commands normalized thrust and body rates, as PX4's offboard interface takes them;
a real vehicle then

* turns normalized thrust into newtons through ``T = thrust_norm * thrust_max_n`` (clamped to
  [0, 1] first, as PX4 clamps ``thrust``),
* reaches the commanded rates through its own rate loop, modelled as a first-order lag
  ``omega_dot = (omega_cmd - omega) / rate_tau_s`` with the command clamped to the rate limits,
* stands on the ground: it cannot sink below ``z = 0`` (home altitude), sits level with zero
  velocity while the thrust cannot lift it, and lifts off when it can.

Each feature is a field of :class:`~sitl_mock.config.VehicleConfig`; ``dynamics.step`` itself is
unchanged, so the in-process simulation and the mock share the same plant.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sitl_mock.config import VehicleConfig
from sitl_mock.dynamics import Mat3, PlantParams, PlantState, Vec3, acceleration, initial_state
from sitl_mock.dynamics import step as plant_step

GROUND_Z_M = 0.0  # NED down of the ground (home altitude)


class VehicleState(NamedTuple):
    plant: PlantState
    omega_frd_rad_s: Vec3  # body rates actually reached by the rate loop
    thrust_n: float  # thrust applied during the last step
    on_ground: bool  # in ground contact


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
    """Advance the vehicle by ``dt_s`` under normalized thrust and commanded body rates (FRD)."""
    thrust_n = _clamp(thrust_norm, 0.0, 1.0) * vcfg.thrust_max_n
    lim_rp, lim_y = vcfg.rate_max_roll_pitch_rad_s, vcfg.rate_max_yaw_rad_s
    cmd = (
        _clamp(omega_cmd_frd_rad_s[0], -lim_rp, lim_rp),
        _clamp(omega_cmd_frd_rad_s[1], -lim_rp, lim_rp),
        _clamp(omega_cmd_frd_rad_s[2], -lim_y, lim_y),
    )
    if vcfg.rate_tau_s > 0.0:
        a = 1.0 - math.exp(-dt_s / vcfg.rate_tau_s)
        w = state.omega_frd_rad_s
        omega = (w[0] + a * (cmd[0] - w[0]), w[1] + a * (cmd[1] - w[1]), w[2] + a * (cmd[2] - w[2]))
    else:
        omega = cmd
    plant = state.plant
    if not vcfg.ground_contact:
        return VehicleState(plant_step(params, plant, thrust_n, omega, dt_s, rng), omega,
                            thrust_n, False)
    if state.on_ground and acceleration(params, plant, thrust_n)[2] >= 0.0:
        # Standing: the ground takes the weight; only yaw can turn; disturbance still evolves.
        omega = (0.0, 0.0, omega[2])
        nxt = plant_step(params, plant, thrust_n, omega, dt_s, rng)
        nxt = nxt._replace(
            p_ned_m=(plant.p_ned_m[0], plant.p_ned_m[1], GROUND_Z_M),
            v_ned_m_s=(0.0, 0.0, 0.0), r_body_to_ned=level(nxt.r_body_to_ned),
        )
        return VehicleState(nxt, omega, thrust_n, True)
    nxt = plant_step(params, plant, thrust_n, omega, dt_s, rng)
    if nxt.p_ned_m[2] > GROUND_Z_M:  # touchdown (or a fall): stop on the ground
        nxt = nxt._replace(
            p_ned_m=(nxt.p_ned_m[0], nxt.p_ned_m[1], GROUND_Z_M), v_ned_m_s=(0.0, 0.0, 0.0),
            r_body_to_ned=level(nxt.r_body_to_ned),
        )
        return VehicleState(nxt, (0.0, 0.0, omega[2]), thrust_n, True)
    return VehicleState(nxt, omega, thrust_n, False)
