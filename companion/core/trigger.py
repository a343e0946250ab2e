"""Event-trigger rule (36) and the transmission policy a MAVLink link needs.

(36b): transmit at the first step where

    b^T b (theta1 e_p^T e_p + theta2 e_v^T e_v + theta3 ||S(r3) r3d||^2 + y) >= 1,

with b = Omega_held - Omega_hat.  theta = 0 leaves b^T b y >= 1, the fixed threshold
||b|| >= 1 / sqrt(y) (Remark 6).  The rule is continuous-time; here it is checked once per
control step (docs/interpretations.md 10), so the shortest interval is one step.

Around it, for a real autopilot:
* ``keepalive``: PX4 leaves OFFBOARD when no setpoint arrived for COM_OF_LOSS_T (1 s), so a
  setpoint is re-sent when the link has been silent for ``max_silence_s``;
* ``thrust``: thrust and body rates travel in one SET_ATTITUDE_TARGET, so both are held between
  transmissions; optionally a transmission is also bought when the held thrust is off by
  ``thrust_deviation_n`` or more (0 disables the term);
* ``periodic``: the baseline of streaming at a fixed rate.
Every transmission carries its cause.
"""

from __future__ import annotations

from dataclasses import dataclass

CAUSE_INITIAL = "initial"
CAUSE_TRIGGER = "trigger"
CAUSE_THRUST = "thrust"
CAUSE_KEEPALIVE = "keepalive"
CAUSE_PERIODIC = "periodic"
CAUSES = (CAUSE_INITIAL, CAUSE_TRIGGER, CAUSE_THRUST, CAUSE_KEEPALIVE, CAUSE_PERIODIC)


@dataclass(frozen=True, slots=True)
class TriggerParams:
    """Parameters of rule (36) and of the transmission policy."""

    theta1: float
    theta2: float
    theta3: float
    y: float
    max_silence_s: float = 0.5
    thrust_deviation_n: float = 0.0
    periodic: bool = False
    period_s: float = 0.02


def trigger_value(p: TriggerParams, b_sq: float, e_p_sq: float, e_v_sq: float, s_sq: float) -> float:
    """Left-hand side of (36b); an event is due when it is >= 1."""
    return b_sq * (p.theta1 * e_p_sq + p.theta2 * e_v_sq + p.theta3 * s_sq + p.y)


def decide(
    p: TriggerParams, t_s: float, t_last_s: float | None, value: float, thrust_error_n: float
) -> str:
    """Cause of a transmission at ``t_s``, or "" for none.

    ``t_last_s`` is the time of the last transmission (None before the first);
    ``value`` is ``trigger_value``; ``thrust_error_n`` is |T - T_held|.
    """
    if t_last_s is None:
        return CAUSE_INITIAL
    silent_s = t_s - t_last_s
    if p.periodic:
        # 1e-9 s of slack so a period that is a whole number of steps is not missed by rounding
        return CAUSE_PERIODIC if silent_s >= p.period_s - 1e-9 else ""
    if value >= 1.0:
        return CAUSE_TRIGGER
    if p.thrust_deviation_n > 0.0 and thrust_error_n >= p.thrust_deviation_n:
        return CAUSE_THRUST
    if silent_s >= p.max_silence_s - 1e-9:
        return CAUSE_KEEPALIVE
    return ""
