"""The handful of PX4 parameters the mock implements, and PX4's parameter protocol encoding.

PX4 sends every parameter in PARAM_VALUE's float field *bytewise* (an INT32 parameter's four bytes
reinterpreted as a float: MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), so the integer 5 is not
sent as 5.0.  :func:`encode` / :func:`decode` do that reinterpretation.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.config import AutopilotConfig

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str  # PX4 name, at most 16 characters
    field: str  # AutopilotConfig field holding its start value
    kind: int  # REAL32 or INT32
    lo: float
    hi: float
    allowed: tuple[int, ...] = ()  # for enumerations


SPECS = (
    ParamSpec("COM_DISARM_LAND", "com_disarm_land_s", REAL32, -1.0, 20.0),
    ParamSpec("COM_DISARM_PRFLT", "com_disarm_prflt_s", REAL32, -1.0, 60.0),
    ParamSpec("COM_OBL_RC_ACT", "com_obl_rc_act", INT32, 0, 5, (0, 3, 4, 5)),
    ParamSpec("COM_OF_LOSS_T", "com_of_loss_t_s", REAL32, 0.0, 60.0),
    ParamSpec("MIS_TAKEOFF_ALT", "mis_takeoff_alt_m", REAL32, 0.0, 80.0),
    ParamSpec("MPC_LAND_SPEED", "mpc_land_speed_m_s", REAL32, 0.1, 5.0),
    ParamSpec("MPC_TKO_SPEED", "mpc_tko_speed_m_s", REAL32, 0.1, 5.0),
    ParamSpec("RTL_RETURN_ALT", "rtl_return_alt_m", REAL32, 0.0, 150.0),
)
BY_NAME = {s.name: s for s in SPECS}


def initial_values(cfg: AutopilotConfig) -> dict[str, float]:
    return {s.name: float(getattr(cfg, s.field)) for s in SPECS}


def encode(spec: ParamSpec, value: float) -> float:
    """The float PARAM_VALUE carries for ``value`` (bytewise for INT32)."""
    if spec.kind == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode(spec: ParamSpec, wire: float, wire_type: int) -> float | None:
    """Value of a PARAM_SET field, or None if the type or the value is unacceptable."""
    if spec.kind == INT32:
        if wire_type == INT32:
            value = float(struct.unpack("<i", struct.pack("<f", wire))[0])
        elif wire_type == REAL32 and math.isfinite(wire) and wire == int(wire):
            value = float(wire)  # a client that casts instead of encoding bytewise
        else:
            return None
        if spec.allowed and int(value) not in spec.allowed:
            return None
    else:
        if wire_type != REAL32 or not math.isfinite(wire):
            return None
        value = float(wire)
    if not spec.lo <= value <= spec.hi:
        return None
    return value


def param_value_msg(index: int, values: dict[str, float]) -> object:
    spec = SPECS[index]
    return mavlink.MAVLink_param_value_message(
        spec.name.encode(), encode(spec, values[spec.name]), spec.kind, len(SPECS), index)
