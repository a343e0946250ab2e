"""Rigid-body quadrotor plant, model (1)-(2) of the paper, with the true (unknown) mass.

This is the vehicle the controller flies, in the in-process simulation and inside the mock
autopilot. It never imports ``companion``: the plant cannot share the controller's bugs.

Frames: NED inertial (gravity is ``+g e3``), FRD body; ``R`` maps body to inertial and is stored
row-major as a 9-tuple.  Model:

    p_dot = v                                   (1a)
    v_dot = f / m + g e3 + d,   f = -T R e3     (1b), (2)
    R_dot = R S(Omega)                          (1c)

optionally with linear drag ``- (k_v / m) v`` added to (1b) (PX4 SIH's first-order drag
``-SIH_KDV v``, still air; ``drag_n_per_m_s = k_v``, 0 in the paper's model).

(1c) is integrated with the exponential map (Rodrigues) and re-orthonormalized every step, so
``R`` stays on SO(3) over arbitrarily long runs.

The disturbance ``d`` follows (41):

    d_dot = 10 diag(13.5, 15, 14)^-1 [-d + diag(8, 7.5, 11) w]

i.e. a first-order lag with time constants ``tau = (1.35, 1.5, 1.4) s`` driven by
``gain * w``.  The paper leaves the sampling of the white noise ``w`` open; here ``w`` is a
zero-mean, unit-variance Gaussian sample redrawn every ``noise_sample_s`` seconds and held in
between, and ``d`` is integrated exactly for the held ``w``.  The generator is injected
(``numpy.random.Generator``), so one seed gives one run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]

IDENTITY: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Physical constants of the simulated vehicle (the truth the controller does not know)."""

    mass_kg: float = 0.53  # m, true mass (Section V)
    gravity_m_s2: float = 9.81  # g
    disturbance: bool = False  # False: d = 0 (Case 1); True: d from (41) (Case 2)
    disturbance_tau_s: Vec3 = (1.35, 1.5, 1.4)  # 10^-1 diag(13.5, 15, 14), s
    disturbance_gain_m_s2: Vec3 = (8.0, 7.5, 11.0)  # diag(8, 7.5, 11) in (41), m/s^2 per unit w
    noise_sample_s: float = 0.001  # hold interval of the white noise w in (41), s
    drag_n_per_m_s: float = 0.0  # k_v: linear drag force -k_v v, N per m/s (0: none, as (1b))

    def __post_init__(self) -> None:
        if not self.mass_kg > 0.0:
            raise ValueError(f"mass_kg must be > 0, got {self.mass_kg}")
        if not self.drag_n_per_m_s >= 0.0:
            raise ValueError(f"drag_n_per_m_s must be >= 0, got {self.drag_n_per_m_s}")
        if not self.noise_sample_s > 0.0:
            raise ValueError(f"noise_sample_s must be > 0, got {self.noise_sample_s}")
        if any(not tau > 0.0 for tau in self.disturbance_tau_s):
            raise ValueError(f"disturbance_tau_s must be > 0, got {self.disturbance_tau_s}")


class PlantState(NamedTuple):
    """Full truth state of the vehicle at time ``t_s``."""

    t_s: float
    p_ned_m: Vec3
    v_ned_m_s: Vec3
    r_body_to_ned: Mat3  # row-major rotation matrix R
    d_ned_m_s2: Vec3  # external disturbance d (acceleration)
    w_noise: Vec3  # current held white-noise sample of (41)
    t_next_noise_s: float  # when w is redrawn next


def initial_state(
    p_ned_m: Vec3 = (0.0, 0.0, 0.0),
    v_ned_m_s: Vec3 = (0.0, 0.0, 0.0),
    r_body_to_ned: Mat3 = IDENTITY,
    t_s: float = 0.0,
) -> PlantState:
    """State at rest with zero disturbance; the first noise sample is drawn on the first step."""
    return PlantState(
        t_s, tuple(p_ned_m), tuple(v_ned_m_s), tuple(r_body_to_ned), (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0), t_s,
    )  # type: ignore[arg-type]


def acceleration(params: PlantParams, state: PlantState, thrust_n: float) -> Vec3:
    """v_dot of (1b) with (2): ``-T/m R e3 + g e3 + d (- k_v/m v)`` in NED, m/s^2."""
    r = state.r_body_to_ned
    d = state.d_ned_m_s2
    k = -thrust_n / params.mass_kg
    if params.drag_n_per_m_s > 0.0:
        c = params.drag_n_per_m_s / params.mass_kg
        v = state.v_ned_m_s
        return (k * r[2] + d[0] - c * v[0], k * r[5] + d[1] - c * v[1],
                k * r[8] + params.gravity_m_s2 + d[2] - c * v[2])
    return (k * r[2] + d[0], k * r[5] + d[1], k * r[8] + params.gravity_m_s2 + d[2])


def _advance_disturbance(
    params: PlantParams, d: Vec3, w: Vec3, t_s: float, t_next: float, dt_s: float,
    rng: np.random.Generator,
) -> tuple[Vec3, Vec3, float]:
    """Integrate (41) exactly over ``dt_s`` with ``w`` held piecewise constant."""
    t_end = t_s + dt_s
    tau = params.disturbance_tau_s
    gain = params.disturbance_gain_m_s2
    t = t_s
    while True:
        if t_next <= t + 1e-12:
            sample = rng.standard_normal(3)
            w = (float(sample[0]), float(sample[1]), float(sample[2]))
            t_next += params.noise_sample_s
            if t_next <= t:  # a long gap: resynchronise the noise clock
                t_next = t + params.noise_sample_s
        h = min(t_end, t_next) - t
        if h > 0.0:
            d = tuple(
                gain[i] * w[i] + (d[i] - gain[i] * w[i]) * math.exp(-h / tau[i]) for i in range(3)
            )  # type: ignore[assignment]
            t += h
        if t >= t_end - 1e-12:
            return d, w, t_next


def _rotation_step(r: Mat3, wx: float, wy: float, wz: float, dt_s: float) -> Mat3:
    """R exp(S(Omega) dt) by Rodrigues, then Gram-Schmidt on the columns (stays on SO(3))."""
    ax, ay, az = wx * dt_s, wy * dt_s, wz * dt_s
    th2 = ax * ax + ay * ay + az * az
    if th2 < 1e-24:
        e = IDENTITY
    else:
        th = math.sqrt(th2)
        s = math.sin(th) / th
        c = (1.0 - math.cos(th)) / th2
        e = (
            1.0 - c * (ay * ay + az * az), -s * az + c * ax * ay, s * ay + c * ax * az,
            s * az + c * ax * ay, 1.0 - c * (ax * ax + az * az), -s * ax + c * ay * az,
            -s * ay + c * ax * az, s * ax + c * ay * az, 1.0 - c * (ax * ax + ay * ay),
        )
    m = (
        r[0] * e[0] + r[1] * e[3] + r[2] * e[6], r[0] * e[1] + r[1] * e[4] + r[2] * e[7],
        r[0] * e[2] + r[1] * e[5] + r[2] * e[8],
        r[3] * e[0] + r[4] * e[3] + r[5] * e[6], r[3] * e[1] + r[4] * e[4] + r[5] * e[7],
        r[3] * e[2] + r[4] * e[5] + r[5] * e[8],
        r[6] * e[0] + r[7] * e[3] + r[8] * e[6], r[6] * e[1] + r[7] * e[4] + r[8] * e[7],
        r[6] * e[2] + r[7] * e[5] + r[8] * e[8],
    )
    return orthonormalize(m)


def orthonormalize(m: Mat3) -> Mat3:
    """Nearest-frame correction by Gram-Schmidt on the columns (third column = c1 x c2)."""
    c1x, c1y, c1z = m[0], m[3], m[6]
    n = 1.0 / math.sqrt(c1x * c1x + c1y * c1y + c1z * c1z)
    c1x, c1y, c1z = c1x * n, c1y * n, c1z * n
    c2x, c2y, c2z = m[1], m[4], m[7]
    k = c1x * c2x + c1y * c2y + c1z * c2z
    c2x, c2y, c2z = c2x - k * c1x, c2y - k * c1y, c2z - k * c1z
    n = 1.0 / math.sqrt(c2x * c2x + c2y * c2y + c2z * c2z)
    c2x, c2y, c2z = c2x * n, c2y * n, c2z * n
    c3x = c1y * c2z - c1z * c2y
    c3y = c1z * c2x - c1x * c2z
    c3z = c1x * c2y - c1y * c2x
    return (c1x, c2x, c3x, c1y, c2y, c3y, c1z, c2z, c3z)


def step(
    params: PlantParams,
    state: PlantState,
    thrust_n: float,
    omega_frd_rad_s: Vec3,
    dt_s: float,
    rng: np.random.Generator,
) -> PlantState:
    """Advance the truth by ``dt_s`` with thrust ``T`` (N) and body rates Omega (rad/s, FRD) held.

    Translation uses the trapezoidal rule on p and explicit Euler on v (the force is taken at the
    start of the interval, as a zero-order-hold actuator delivers it).  ``dt_s`` must be > 0.
    """
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    ax, ay, az = acceleration(params, state, thrust_n)
    v = state.v_ned_m_s
    p = state.p_ned_m
    vn = (v[0] + ax * dt_s, v[1] + ay * dt_s, v[2] + az * dt_s)
    h = 0.5 * dt_s
    pn = (p[0] + (v[0] + vn[0]) * h, p[1] + (v[1] + vn[1]) * h, p[2] + (v[2] + vn[2]) * h)
    rn = _rotation_step(state.r_body_to_ned, *omega_frd_rad_s, dt_s)
    if params.disturbance:
        d, w, t_next = _advance_disturbance(
            params, state.d_ned_m_s2, state.w_noise, state.t_s, state.t_next_noise_s, dt_s, rng
        )
    else:
        d, w, t_next = state.d_ned_m_s2, state.w_noise, state.t_next_noise_s
    return PlantState(state.t_s + dt_s, pn, vn, rn, d, w, t_next)
