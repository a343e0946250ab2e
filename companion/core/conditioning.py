"""Reference conditioning: from discrete, noisy, late position reports to a smooth p_d(t).

The paper assumes a continuous, noise-free p_d.  Fed with a 20 Hz staircase, the high-gain
observer (20) (epsilon = 0.08 s) turns every step into a velocity spike; through alpha_dot
(filter (17), zeta_p = 0.02 s) and f_d_dot (filter (31), zeta_v = 0.04 s) a 5 mm step in p_d
becomes a jump of several rad/s in r3d_dot and so in Omega_hat (37), and rule (36) fires at
nearly every control step.  The controller's chain amplifies *discontinuities* of p_d, so the
cure is a reference that is continuous and smooth, and delayed as little as possible:

1. **Kalman filter** on the report timestamps, one constant-acceleration (white-jerk) model
   per NED axis.  It weighs each report against the motion model (noise) and predicts the
   target to the control instant (latency, gaps between reports).  Reports are used in
   timestamp order: a duplicate or an out-of-order report is dropped and counted; a
   non-finite one is refused and counted.
2. **Smoother**: a critically damped second-order follower with the Kalman prediction's
   velocity and acceleration as feed-forward, so it tracks a moving target without lag while
   the position corrections of each report are spread over ~1 / omega seconds.  Its
   acceleration and its position error are bounded, which also makes the approach to a far
   target (take-off, the return of reports after a gap) gentle.
3. **Gap**: when no report arrived for ``timeout_s``, the predicted velocity and acceleration
   decay to zero with time constant ``hold_decay_s``: the reference comes to rest where the
   target was last seen moving, and the vehicle holds there.  The first report after the gap
   restarts the Kalman filter from that report; the smoother brings the reference back.

The output is (p_d, p_d_dot): p_d goes to the controller as its reference; p_d_dot replaces the
observer's estimate when ``velocity_source = "conditioner"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ConditionerParams:
    order: int  # Kalman states per axis: 2 const. velocity, 3 const. acceleration, 4 const. jerk
    noise_m: float  # report noise std per axis (Kalman measurement noise), m
    process_psd: float  # PSD of the white highest derivative of the target model, SI
    smoother_hz: float  # natural frequency of the smoother, Hz
    max_accel_m_s2: float  # bound on the smoother's acceleration
    max_error_m: float  # bound on the position error the smoother closes at once
    timeout_s: float  # a gap longer than this holds the reference
    hold_decay_s: float  # time constant of the velocity decay during a gap
    init_speed_m_s: float = 2.0  # prior std of the target's speed at the first report
    init_accel_m_s2: float = 2.0  # prior std of its acceleration (and of its jerk, per second)

    def __post_init__(self) -> None:
        if self.order not in (2, 3, 4, 5):
            raise ValueError(f"Kalman model order must be 2 to 5, got {self.order}")


class KalmanState(NamedTuple):
    """Polynomial target model per axis: x = (p, v, a, j)[:order] for each of N, E, D.

    The covariance is shared by the three axes (same model, same noise, same report times), so
    it is kept once, as an order x order nested tuple.
    """

    t_s: float  # time of the last accepted report (the filter's time)
    x: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]  # per axis
    cov: tuple[tuple[float, ...], ...]


class ConditionerState(NamedTuple):
    kf: KalmanState | None  # None before the first report, and after a gap
    t_s: float | None  # time of the smoother
    p_s: Vec3
    v_s: Vec3
    a_s: Vec3
    hold_p: Vec3  # where the reference rests during a gap
    dropped: int  # duplicate / out-of-order reports
    refused: int  # non-finite reports


def initial_conditioner() -> ConditionerState:
    z = (0.0, 0.0, 0.0)
    return ConditionerState(None, None, z, z, z, z, 0, 0)


def _transition(n: int, tau: float) -> list[list[float]]:
    """F of the n-state polynomial model: F[i][j] = tau^(j-i) / (j-i)!."""
    return [[tau ** (j - i) / math.factorial(j - i) if j >= i else 0.0 for j in range(n)]
            for i in range(n)]


def _process_noise(n: int, tau: float, q: float) -> list[list[float]]:
    """Q of white noise of PSD q on the n-th derivative, integrated over tau."""
    out = []
    for i in range(n):
        row = []
        for j in range(n):
            a, b = n - 1 - i, n - 1 - j
            row.append(q * tau ** (a + b + 1) / ((a + b + 1) * math.factorial(a) * math.factorial(b)))
        out.append(row)
    return out


def _extrapolate_axis(x: tuple[float, ...], tau: float) -> tuple[float, float, float]:
    """(p, v, a) of one axis at tau after the filter's time."""
    n = len(x)
    p = v = a = 0.0
    for k in range(n):
        c = x[k]
        p += c * tau ** k / math.factorial(k)
        if k >= 1:
            v += c * tau ** (k - 1) / math.factorial(k - 1)
        if k >= 2:
            a += c * tau ** (k - 2) / math.factorial(k - 2)
    return p, v, a


def _extrapolate(kf: KalmanState, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
    tau = t_s - kf.t_s
    e = [_extrapolate_axis(x, tau) for x in kf.x]
    return (e[0][0], e[1][0], e[2][0]), (e[0][1], e[1][1], e[2][1]), (e[0][2], e[1][2], e[2][2])


def add_report(
    cp: ConditionerParams, s: ConditionerState, report_t_s: float, p_ned_m: Vec3
) -> ConditionerState:
    """Fuse one position report taken at ``report_t_s`` (seconds on the controller's clock)."""
    if not (math.isfinite(report_t_s) and all(math.isfinite(x) for x in p_ned_m)):
        return s._replace(refused=s.refused + 1)
    kf = s.kf
    n = cp.order
    r = cp.noise_m * cp.noise_m
    if kf is not None and report_t_s <= kf.t_s:
        return s._replace(dropped=s.dropped + 1)
    if kf is None:
        prior = [r, cp.init_speed_m_s ** 2] + [cp.init_accel_m_s2 ** 2] * 3
        cov = tuple(tuple(prior[i] if i == j else 0.0 for j in range(n)) for i in range(n))
        x = tuple((p_ned_m[i],) + (0.0,) * (n - 1) for i in range(3))
        new = KalmanState(report_t_s, x, cov)  # type: ignore[arg-type]
        if s.t_s is None:  # very first report: the smoother starts on it
            z = (0.0, 0.0, 0.0)
            return s._replace(kf=new, p_s=tuple(p_ned_m), v_s=z, a_s=z)  # type: ignore[arg-type]
        return s._replace(kf=new)
    tau = report_t_s - kf.t_s
    f = _transition(n, tau)
    q = _process_noise(n, tau, cp.process_psd)
    p = kf.cov
    fp = [[sum(f[i][k] * p[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    pp = [[sum(fp[i][k] * f[j][k] for k in range(n)) + q[i][j] for j in range(n)]
          for i in range(n)]
    inv = 1.0 / (pp[0][0] + r)
    gain = [pp[i][0] * inv for i in range(n)]
    cov = tuple(tuple(pp[i][j] - gain[i] * pp[0][j] for j in range(n)) for i in range(n))
    xs = []
    for axis in range(3):
        xa = [sum(f[i][k] * kf.x[axis][k] for k in range(n)) for i in range(n)]
        inn = p_ned_m[axis] - xa[0]
        xs.append(tuple(xa[i] + gain[i] * inn for i in range(n)))
    return s._replace(kf=KalmanState(report_t_s, tuple(xs), cov))  # type: ignore[arg-type]


def _sat(x: float, lim: float) -> float:
    return lim if x > lim else (-lim if x < -lim else x)


def reference_at(
    cp: ConditionerParams, s: ConditionerState, t_s: float
) -> tuple[ConditionerState, Vec3, Vec3]:
    """Advance the smoother to ``t_s``; returns (state, p_d, p_d_dot)."""
    kf = s.kf
    if kf is None and s.t_s is None:
        raise ValueError("no reference report has arrived yet")
    if kf is not None and t_s - kf.t_s > cp.timeout_s:
        # gap: extrapolate to the timeout, then let velocity and acceleration decay to rest
        t0 = kf.t_s + cp.timeout_s
        p0, v0, a0 = _extrapolate(kf, t0)
        tc = cp.hold_decay_s
        hold = tuple(p0[i] + v0[i] * tc + a0[i] * tc * tc for i in range(3))
        s = s._replace(kf=None, hold_p=hold)  # type: ignore[arg-type]
        kf = None
    if kf is None:  # resting during a gap: a target at hold_p, at rest
        goal_p, goal_v, goal_a = s.hold_p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    else:
        goal_p, goal_v, goal_a = _extrapolate(kf, t_s)
    if s.t_s is None:
        s = s._replace(t_s=t_s, p_s=goal_p, v_s=goal_v)
    dt = t_s - s.t_s
    p_s, v_s, a_s = s.p_s, s.v_s, s.a_s
    if dt > 0.0:
        w = 2.0 * math.pi * cp.smoother_hz
        w2, w3 = w * w, w * w * w
        # sub-steps keep the explicit integration accurate (w h <= 0.05) at any control rate
        n = max(1, int(math.ceil(dt * w / 0.05)))
        h = dt / n
        ps, vs, as_ = list(p_s), list(v_s), list(a_s)
        for _ in range(n):
            for i in range(3):
                # critically damped triple pole at -w on the error to the prediction, with its
                # velocity and acceleration as feed-forward; bounded, so that a far goal is
                # approached gently
                err = _sat(goal_p[i] - ps[i], cp.max_error_m)
                jerk = w3 * err + 3.0 * w2 * (goal_v[i] - vs[i]) + 3.0 * w * (goal_a[i] - as_[i])
                as_[i] = _sat(as_[i] + jerk * h, cp.max_accel_m_s2)
                vs[i] += as_[i] * h
                ps[i] += vs[i] * h
        p_s, v_s, a_s = (ps[0], ps[1], ps[2]), (vs[0], vs[1], vs[2]), (as_[0], as_[1], as_[2])
    return s._replace(t_s=t_s, p_s=p_s, v_s=v_s, a_s=a_s), p_s, v_s
