"""PX4 flight modes as the mock knows them, and what each one flies.

PX4 reports its mode in HEARTBEAT.custom_mode as ``(main_mode << 16) | (sub_mode << 24)``; a
DO_SET_MODE command carries ``param2 = main_mode`` and ``param3 = sub_mode``.  The autonomous modes
are flown with the PX4-like cascade (``sitl_mock.cascade``) through :func:`auto_setpoint`.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

from sitl_mock.cascade import NAN, Setpoint
from sitl_mock.dynamics import Vec3

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = (
    1, 2, 3, 4, 5, 6, 7)
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6


class Mode(Enum):
    """Modes the mock can be in, valued (main_mode, sub_mode)."""

    POSCTL = (MAIN_POSCTL, 0)
    HOLD = (MAIN_AUTO, SUB_LOITER)
    TAKEOFF = (MAIN_AUTO, SUB_TAKEOFF)
    LAND = (MAIN_AUTO, SUB_LAND)
    RTL = (MAIN_AUTO, SUB_RTL)
    OFFBOARD = (MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)


MANUAL_MAINS = (MAIN_MANUAL, MAIN_ALTCTL, MAIN_ACRO, MAIN_STABILIZED)  # need RC: rejected
FAILSAFE_MODE = {0: Mode.POSCTL, 3: Mode.RTL, 4: Mode.LAND, 5: Mode.HOLD}  # COM_OBL_RC_ACT


def mode_from_command(main: int, sub: int) -> Mode | None:
    """The mode a DO_SET_MODE (main, sub) selects, or None if the mock has no such mode."""
    if main == MAIN_POSCTL:
        return Mode.POSCTL
    if main == MAIN_OFFBOARD:
        return Mode.OFFBOARD
    if main == MAIN_AUTO:
        return {SUB_LOITER: Mode.HOLD, SUB_TAKEOFF: Mode.TAKEOFF, SUB_LAND: Mode.LAND,
                SUB_RTL: Mode.RTL}.get(sub)
    return None


def mode_from_custom(custom_mode: int) -> Mode | None:
    return mode_from_command((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


class AutoTask(NamedTuple):
    """What an autonomous mode is doing: fixed at mode entry, advanced by :func:`auto_setpoint`."""

    mode: Mode
    anchor_ned_m: Vec3  # where the mode started (hold point, takeoff/land xy)
    yaw_rad: float
    phase: str = ""  # RTL: "climb", "return", "land"
    target_z_ned_m: float = 0.0  # TAKEOFF/RTL altitude setpoint (NED down, so negative up)


def start_task(mode: Mode, p: Vec3, yaw: float, takeoff_alt_m: float, rtl_alt_m: float) -> AutoTask:
    if mode == Mode.TAKEOFF:
        return AutoTask(mode, p, yaw, "", -takeoff_alt_m)
    if mode == Mode.RTL:
        return AutoTask(mode, p, yaw, "climb", min(p[2], -rtl_alt_m))
    return AutoTask(mode, p, yaw)


def auto_setpoint(
    task: AutoTask, p: Vec3, land_speed_m_s: float, tko_speed_m_s: float,
) -> tuple[Setpoint, AutoTask]:
    """Cascade setpoint for the task at position ``p``, and the task's next phase."""
    a = task.anchor_ned_m
    if task.mode in (Mode.HOLD, Mode.POSCTL, Mode.OFFBOARD):
        return Setpoint(a, (0.0, 0.0, 0.0), task.yaw_rad), task
    if task.mode == Mode.TAKEOFF:
        return Setpoint((a[0], a[1], task.target_z_ned_m), (0.0, 0.0, 0.0), task.yaw_rad,
                        vz_max_up_m_s=tko_speed_m_s), task
    if task.mode == Mode.LAND or task.phase == "land":
        return Setpoint((a[0], a[1], NAN), (0.0, 0.0, land_speed_m_s), task.yaw_rad), task
    # RTL
    if task.phase == "climb":
        if abs(p[2] - task.target_z_ned_m) < 0.2:
            task = task._replace(phase="return")
        else:
            return Setpoint((a[0], a[1], task.target_z_ned_m), yaw_rad=task.yaw_rad), task
    if task.phase == "return":
        if math.hypot(p[0], p[1]) < 0.3:
            task = task._replace(phase="land", anchor_ned_m=(0.0, 0.0, p[2]))
            return Setpoint((0.0, 0.0, NAN), (0.0, 0.0, land_speed_m_s), task.yaw_rad), task
        return Setpoint((0.0, 0.0, task.target_z_ned_m), yaw_rad=task.yaw_rad), task
    return Setpoint(a, yaw_rad=task.yaw_rad), task


def takeoff_done(task: AutoTask, p: Vec3) -> bool:
    return task.mode == Mode.TAKEOFF and abs(p[2] - task.target_z_ned_m) < 0.1
