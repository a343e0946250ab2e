"""The vehicle's velocity made consistent with its own position estimate: pure, time passed in.

Why: the controller's position loop closes on two of the autopilot's estimates, p (LOCAL_POSITION_NED
x, y, z) and v (its vx, vy, vz), and assumes v = dp/dt.  PX4's EKF2 does not keep them so: its
GNSS fusion moves the position by more than the velocity says.  Measured on PX4 SITL (SIH, through
the sik57600 emulator, 2026-12-24): over 1 s windows of the tracking flight, the displacement per
second minus the mean of v had a standard deviation of 0.16 / 0.26 / 0.07 m/s (N / E / D).  A
velocity that disagrees with the position by b looks to (14)-(15) like a position error the
loop must hold: e_p ~ b / K_1, 0.06-0.08 m at the 0.35 x K_1 a radio allows, most of that flight's
0.17 m (80 % of its error power was below 0.3 Hz, its mean 0.08 m east).

So each new sample's velocity gets a bias added, the low-pass (time constant ``tau_s``) of the
residual between the displacement since the previous sample and the trapezoid of the two
velocities.  Above 1 / tau_s the autopilot's velocity passes unchanged (it is smooth; the
difference of two positions 20-50 ms apart is not); below, the velocity is the position's own
rate.  Nothing in the paper: this conditions the measurement (14)-(15) are fed, as
companion/core/conditioning.py conditions the target's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from companion.link.events import MAX_SPEED_M_S

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
#: a residual beyond this on any axis is a position reset or a glitch (EKF2's GNSS reset, a bad
#: sample), not the disagreement the bias removes: sample to sample it was at most 0.82 m/s
#: (99.9 % below 0.78) in three PX4 SITL flights through sik57600.  Learnt, a 5 m reset in one
#: 45 ms step would put ~10 m/s into the velocity for about tau
MAX_RESIDUAL_M_S = 2.0


class VelocityBias(NamedTuple):
    t_s: float  # autopilot time of the last sample, s
    p_ned_m: Vec3  # its position, m
    v_ned_m_s: Vec3  # its velocity as the autopilot sent it, m/s
    bias_m_s: Vec3 = ZERO3  # added to the autopilot's velocity, m/s


def consistent_velocity(s: VelocityBias | None, tau_s: float, t_s: float, p_ned_m: Vec3,
                        v_ned_m_s: Vec3) -> tuple[VelocityBias, Vec3]:
    """(new state, the velocity to fly on) for a sample taken at ``t_s`` (autopilot seconds).

    The first sample, a sample not newer than the last (a repeat, or a reboot's clock), a gap
    longer than ``tau_s`` (a lost stream) and a residual beyond MAX_RESIDUAL_M_S (a reset)
    restart the residual from that sample and keep the bias.  The result stays within the
    bound a LOCAL_POSITION_NED velocity is held to (companion/link/events.py).
    """
    b = s.bias_m_s if s is not None else ZERO3
    dt = t_s - s.t_s if s is not None else 0.0
    if s is not None and 0.0 < dt <= tau_s:
        resid = tuple((p_ned_m[i] - s.p_ned_m[i]) / dt - 0.5 * (v_ned_m_s[i] + s.v_ned_m_s[i])
                      for i in range(3))
        if max(abs(r) for r in resid) <= MAX_RESIDUAL_M_S:
            c = 1.0 - math.exp(-dt / tau_s)
            b = tuple(b[i] + c * (resid[i] - b[i]) for i in range(3))  # type: ignore[assignment]
    v = tuple(min(max(v_ned_m_s[i] + b[i], -MAX_SPEED_M_S), MAX_SPEED_M_S) for i in range(3))
    return VelocityBias(t_s, p_ned_m, v_ned_m_s, b), v  # type: ignore[return-value]
