"""High-gain observer (20): the reference's velocity from reference positions alone.

    epsilon pi1_dot = pi2
    epsilon pi2_dot = -lambda1 pi2 - pi1 + p_d          (20a), (20b)
    p_d_dot_hat = pi2 / epsilon

Per axis this is the LTI system x_dot = A x + B p_d with x = (pi1, pi2).  It is discretized
exactly for whatever step arrives (zero-order hold of the reference sample over the step), so
the estimate does not depend on the control rate the way an Euler step would.  The discrete
matrices are cached per (epsilon, lambda1, dt): in flight dt comes from autopilot timestamps in
whole milliseconds, so the cache holds a handful of entries.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

Vec3 = tuple[float, float, float]


class ObserverState(NamedTuple):
    """pi1 (m) and pi2 (m; pi2 / epsilon is the velocity estimate) of (20), per NED axis."""

    pi1_m: Vec3
    pi2_m: Vec3


@lru_cache(maxsize=512)
def discrete_matrices(
    epsilon_s: float, lambda1: float, dt_s: float
) -> tuple[float, float, float, float, float, float]:
    """Exact ZOH discretization of (20): returns (a11, a12, a21, a22, b1, b2).

    x[k+1] = Ad x[k] + Bd p_d, with [Ad Bd; 0 1] = expm([[A, B], [0, 0]] dt).
    """
    a = np.array(
        [[0.0, 1.0 / epsilon_s, 0.0],
         [-1.0 / epsilon_s, -lambda1 / epsilon_s, 1.0 / epsilon_s],
         [0.0, 0.0, 0.0]]
    )
    m = expm(a * dt_s)
    return (float(m[0, 0]), float(m[0, 1]), float(m[1, 0]), float(m[1, 1]),
            float(m[0, 2]), float(m[1, 2]))


def observer_step(
    epsilon_s: float, lambda1: float, state: ObserverState, p_d_m: Vec3, dt_s: float
) -> ObserverState:
    """Advance (20) by ``dt_s`` with the reference sample ``p_d_m`` held over the step."""
    if dt_s <= 0.0:
        return state
    a11, a12, a21, a22, b1, b2 = discrete_matrices(epsilon_s, lambda1, dt_s)
    p1 = state.pi1_m
    p2 = state.pi2_m
    return ObserverState(
        (a11 * p1[0] + a12 * p2[0] + b1 * p_d_m[0],
         a11 * p1[1] + a12 * p2[1] + b1 * p_d_m[1],
         a11 * p1[2] + a12 * p2[2] + b1 * p_d_m[2]),
        (a21 * p1[0] + a22 * p2[0] + b2 * p_d_m[0],
         a21 * p1[1] + a22 * p2[1] + b2 * p_d_m[1],
         a21 * p1[2] + a22 * p2[2] + b2 * p_d_m[2]),
    )


def velocity_estimate(epsilon_s: float, state: ObserverState) -> Vec3:
    """p_d_dot_hat = pi2 / epsilon (m/s)."""
    k = 1.0 / epsilon_s
    p2 = state.pi2_m
    return (p2[0] * k, p2[1] * k, p2[2] * k)
