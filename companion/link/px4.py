"""PX4 flight-mode conventions: ``custom_mode`` decoding and DO_SET_MODE parameters.

Why its own module: PX4 packs its mode into HEARTBEAT.custom_mode as
``main_mode << 16 | sub_mode << 24`` (px4_custom_mode.h), but MAV_CMD_DO_SET_MODE takes
the *unshifted* numbers in param2/param3. Mixing the two (sending ``6 << 16`` in param2)
is a classic bug PX4 rejects; keeping both directions here keeps them consistent.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

# Main modes (px4_custom_mode.h, PX4_CUSTOM_MAIN_MODE_*)
MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7
MAIN_RATTITUDE = 8

# AUTO sub modes (PX4_CUSTOM_SUB_MODE_AUTO_*)
SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6
SUB_AUTO_FOLLOW_TARGET = 8
SUB_AUTO_PRECLAND = 9

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

MAIN_MODE_NAMES: Mapping[int, str] = MappingProxyType(
    {
        MAIN_MANUAL: "MANUAL",
        MAIN_ALTCTL: "ALTCTL",
        MAIN_POSCTL: "POSCTL",
        MAIN_AUTO: "AUTO",
        MAIN_ACRO: "ACRO",
        MAIN_OFFBOARD: "OFFBOARD",
        MAIN_STABILIZED: "STABILIZED",
        MAIN_RATTITUDE: "RATTITUDE",
    }
)
AUTO_SUB_MODE_NAMES: Mapping[int, str] = MappingProxyType(
    {
        SUB_AUTO_READY: "READY",
        SUB_AUTO_TAKEOFF: "TAKEOFF",
        SUB_AUTO_LOITER: "LOITER",
        SUB_AUTO_MISSION: "MISSION",
        SUB_AUTO_RTL: "RTL",
        SUB_AUTO_LAND: "LAND",
        SUB_AUTO_FOLLOW_TARGET: "FOLLOW_TARGET",
        SUB_AUTO_PRECLAND: "PRECLAND",
    }
)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Return ``(main_mode, sub_mode)`` from HEARTBEAT.custom_mode (PX4 layout)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def encode_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Inverse of :func:`decode_custom_mode` (what a PX4 heartbeat carries)."""
    return ((main_mode & 0xFF) << 16) | ((sub_mode & 0xFF) << 24)


def mode_name(main_mode: int, sub_mode: int) -> str:
    """Human name such as ``"OFFBOARD"`` or ``"AUTO.LAND"``; unknown -> ``"MODE(m,s)"``."""
    main = MAIN_MODE_NAMES.get(main_mode)
    if main is None:
        return f"MODE({main_mode},{sub_mode})"
    if main_mode == MAIN_AUTO:
        return f"AUTO.{AUTO_SUB_MODE_NAMES.get(sub_mode, str(sub_mode))}"
    return main


def do_set_mode_params(main_mode: int, sub_mode: int = 0) -> tuple[float, float, float]:
    """param1..3 of MAV_CMD_DO_SET_MODE for PX4: (1, main, sub) -- never shifted."""
    return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main_mode), float(sub_mode)
