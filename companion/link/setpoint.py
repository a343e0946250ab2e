"""The one place a body-rate + thrust setpoint is checked and turned into a message.

Why: "no setpoint with a non-finite value is ever sent" must hold by construction.
``check_setpoint`` is the gate; ``attitude_target_message`` builds SET_ATTITUDE_TARGET
only from its output, with type_mask 128 (ATTITUDE_IGNORE: PX4 uses the body rates
and the thrust; THROTTLE_IGNORE is never set) and the identity quaternion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from companion.link.codec import dialect

ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE = 128
Q_IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)


def check_setpoint(
    omega_frd_rad_s: Sequence[float], thrust_norm: float, max_rate_rad_s: float
) -> tuple[tuple[float, float, float], float] | str:
    """Return ``(rates, thrust)`` as floats, or the refusal kind.

    Kinds: ``setpoint_non_finite`` (NaN/inf, wrong shape, not numbers),
    ``setpoint_thrust_range`` (thrust outside [0, 1]), ``setpoint_rate_range``
    (|rate| above ``max_rate_rad_s``; also keeps float32 packing from overflowing).
    """
    try:
        rates = tuple(float(w) for w in omega_frd_rad_s)
        thrust = float(thrust_norm)
    except (TypeError, ValueError):
        return "setpoint_non_finite"
    if len(rates) != 3 or not all(math.isfinite(v) for v in (*rates, thrust)):
        return "setpoint_non_finite"
    if not 0.0 <= thrust <= 1.0:
        return "setpoint_thrust_range"
    if any(abs(w) > max_rate_rad_s for w in rates):
        return "setpoint_rate_range"
    return (rates[0], rates[1], rates[2]), thrust


def attitude_target_message(
    time_boot_ms: int,
    target_system: int,
    target_component: int,
    omega_frd_rad_s: tuple[float, float, float],
    thrust_norm: float,
) -> Any:
    """SET_ATTITUDE_TARGET carrying body rates (FRD, rad/s) and normalized thrust."""
    return dialect.MAVLink_set_attitude_target_message(
        time_boot_ms,
        target_system,
        target_component,
        ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
        list(Q_IDENTITY_WXYZ),
        omega_frd_rad_s[0],
        omega_frd_rad_s[1],
        omega_frd_rad_s[2],
        thrust_norm,
    )
