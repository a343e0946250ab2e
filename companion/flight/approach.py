"""Take-off and approach reference: from where the vehicle stands to the moving target, smoothly.

Why: the controller (Section IV) is a tracking law; handed a reference metres away it asks for
forces that saturate thrust and rates.  So take-off and approach are flown by the *same*
controller on a synthetic reference that starts at the vehicle's own position at rest and moves
towards a goal (first straight up to the take-off altitude, then the target) with

    v_des = v_goal + sat(k (p_goal - p_a), v_max),
    v_a(k+1) = v_a(k) + (v_goal(k+1) - v_goal(k)) + sat(v_des - v_a(k) - (v_goal(k+1) - v_goal(k)), a_max dt),

i.e. at most ``v_max`` relative to the goal, with the goal's own acceleration taken in full and
at most ``a_max`` more relative to it (so p_d is C^1 and p_d_dot continuous: no jump reaches the
observer (20) or the filters (17), (31)), and exponential convergence with rate ``k`` once close
(the error obeys e' = -k e while nothing saturates).  Why the goal's acceleration is not under the
bound: a target circling as (40) accelerates at 1.0-1.1 m/s^2; with a bound of 1.5 m/s^2 on the
total, the approach settled in 8 of 64 start phases into an orbit 1 m behind the target and
never met it (seen on PX4 SITL: "approach did not meet the target within 60 s").  Relative to
the goal, the error is then a double integrator under a bounded correction, which converges.
Pure: the state is a value and time is a parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ApproachParams:
    speed_m_s: float  # v_max: speed relative to the goal (flight.approach_speed_m_s)
    gain_1_s: float = 2.0  # k: convergence rate near the goal, 1/s
    accel_m_s2: float = 3.0  # a_max: above the target's own acceleration (paper (40): ~1.1)
    # time constant of a first-order lag on p_a's acceleration, s (0: none).  Why: each kink of
    # v_a (the bounded correction switching on, off or turning) is a step of alpha_dot through
    # filter (17), and filter (31) turns a 1 m/s^2 step into ~2.7 rad/s of Omega_hat (37) for
    # tens of ms (Table II's zeta_v, 0.85 kg): on PX4 that spike saturated the rates and tripped
    # the supervisor early in the approach.  The lag makes p_a C^2.
    accel_tau_s: float = 0.0


class ApproachState(NamedTuple):
    t_s: float  # autopilot time of the last update, s
    p_ned_m: Vec3  # p_a
    v_ned_m_s: Vec3  # v_a
    goal_ned_m: Vec3 | None = None  # the goal at t_s (None: just started or goal switched)
    goal_v_ned_m_s: Vec3 | None = None  # the goal's velocity over the last step (None: as above)
    a_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)  # p_a's acceleration over the last step (accel_tau_s > 0)


def start_approach(t_s: float, p_ned_m: Vec3,
                   v_ned_m_s: Vec3 = (0.0, 0.0, 0.0)) -> ApproachState:
    """Where the vehicle is, moving as it moves (so e_p(0) = 0 and e_v(0) = 0 at take-off)."""
    return ApproachState(t_s, p_ned_m, v_ned_m_s)


def approach_step(
    ap: ApproachParams, s: ApproachState, t_s: float, goal_p_ned_m: Vec3, goal_v_ned_m_s: Vec3
) -> ApproachState:
    """Advance p_a to ``t_s`` (seconds) towards the goal; a non-positive dt changes nothing.

    The feed-forward is the goal's own displacement over the step (its velocity only on the
    first step after a switch), and the feedback acts on the error at the start of the step, so
    that unsaturated the error shrinks exactly by (1 - k dt) per step: no lag behind a moving
    goal from sampling (a velocity sample at the step's end would leave a bias of a dt / 2k).
    """
    dt = t_s - s.t_s
    if not dt > 0.0:
        return s
    p, v = s.p_ned_m, s.v_ned_m_s
    v_start = v
    prev = s.goal_ned_m
    if prev is None:
        prev = goal_p_ned_m
        goal_v = goal_v_ned_m_s
    else:
        goal_v = tuple((goal_p_ned_m[i] - prev[i]) / dt for i in range(3))  # type: ignore[assignment]
    gv_prev = s.goal_v_ned_m_s
    if gv_prev is not None:  # the goal's own velocity change, taken in full
        v = (v[0] + goal_v[0] - gv_prev[0], v[1] + goal_v[1] - gv_prev[1],
             v[2] + goal_v[2] - gv_prev[2])
    e = [prev[i] - p[i] for i in range(3)]
    fb = [ap.gain_1_s * x for x in e]
    n = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
    if n > ap.speed_m_s:
        fb = [x * ap.speed_m_s / n for x in fb]
    dv = [goal_v[i] + fb[i] - v[i] for i in range(3)]
    nd = math.sqrt(dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2)
    lim = ap.accel_m_s2 * dt
    if nd > lim:
        dv = [x * lim / nd for x in dv]
    v_new = (v[0] + dv[0], v[1] + dv[1], v[2] + dv[2])
    a_new = s.a_ned_m_s2
    if ap.accel_tau_s > 0.0:  # the acceleration asked for, lagged
        c = 1.0 - math.exp(-dt / ap.accel_tau_s)
        a_new = tuple(a_new[i] + c * ((v_new[i] - v_start[i]) / dt - a_new[i])  # type: ignore[assignment]
                      for i in range(3))
        v_new = (v_start[0] + a_new[0] * dt, v_start[1] + a_new[1] * dt, v_start[2] + a_new[2] * dt)
    p_new = (p[0] + v_new[0] * dt, p[1] + v_new[1] * dt, p[2] + v_new[2] * dt)
    return ApproachState(t_s, p_new, v_new, goal_p_ned_m, tuple(goal_v), a_new)  # type: ignore[arg-type]


def switch_goal(s: ApproachState, keep_goal_velocity: bool = False) -> ApproachState:
    """Forget the previous goal (its displacement to a new goal is no velocity); with
    ``keep_goal_velocity`` (the same goal, whose displacement is no velocity, as raw reports'
    staircase) keep its last velocity, so the change of the given velocity is fed forward."""
    if keep_goal_velocity:
        return s._replace(goal_ned_m=None)
    return s._replace(goal_ned_m=None, goal_v_ned_m_s=None)


def distance_m(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
