"""Fit the channel: which telemetry the flight asks for, at what rate, within a byte budget.

Why: asked at 100 Hz, LOCAL_POSITION_NED + ATTITUDE_QUATERNION alone are 10 kB/s, 1.7 times
what a 57 600 baud radio carries (5 760 B/s), before PX4's default streams and before a single
setpoint.  With a link capacity ``C`` (B/s, both directions together: a SiK radio is
half-duplex) and a share ``s`` (``[link]`` of the flight config), the plan keeps

    uplink (HEARTBEAT 1 Hz, TIMESYNC, setpoints at the reserved rate)
    + downlink (HEARTBEAT, TIMESYNC answers, ATTITUDE_TARGET 10 Hz, EXTENDED_SYS_STATE,
      HOME_POSITION, GPS_GLOBAL_ORIGIN, STATUSTEXT 1 Hz, other traffic, and the two state
      streams at rate r)
    <= s C

by lowering ``r`` from ``flight.state_stream_hz`` as far as it must (never below
``1 / flight.dt_max_s``, where the controller's dt clamp would start lying: then the plan
refuses with one line), and switches every other stream PX4 (or the mock) sends by default
off with SET_MESSAGE_INTERVAL -1.  Frame sizes are MAVLink 2's: 10 header bytes + payload +
2 CRC (12 bytes around the payload; 13 more when signed), the payload at its full length in
this dialect: PX4 trims trailing zero bytes, so the plan is an upper bound.

Without a capacity (``capacity_bytes_s = 0``) there is no plan: the session asks for the
streams it always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from companion.link.codec import dialect as d
from companion.link.session_config import DEFAULT_STREAMS_OFF

FRAME_OVERHEAD_B = 12  # MAVLink 2: 10 header + 2 CRC, unsigned
SIGNATURE_B = 13  # MAVLink 2 signature block when signed
ECHO_HZ = 10.0  # ATTITUDE_TARGET: PX4's onboard default ([link] echo_hz may ask for less)
STATUS_HZ = {  # streams the flight reads (or keeps in its log) besides the state and the echo, Hz
    d.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,  # landed state
    d.MAVLINK_MSG_ID_HOME_POSITION: 0.2,  # home / origin: target reports in WGS-84 -> local NED
    d.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.2,
    # PX4's texts (queued: one per period at most), kept for the tlog.  PX4's onboard link asks
    # STATUSTEXT at 20 Hz, and its data-rate budget (Mavlink::update_rate_mult) counts a full
    # 66 B frame at that rate whether or not a text is queued: at MAV_X_RATE 2880 B/s (a SiK
    # radio's TELEM port) that 1 320 B/s slowed every other stream by 0.72 (PX4 SITL, `mavlink
    # status`: "tx rate mult: 0.720"; the state asked at 22.9 Hz came at 16.5 Hz).  1 Hz costs 66 B/s.
    d.MAVLINK_MSG_ID_STATUSTEXT: 1.0,
}
STATE_STREAMS = (d.MAVLINK_MSG_ID_LOCAL_POSITION_NED, d.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)

#: PX4's onboard-link defaults (and the mock's) the flight never reads, beyond the session's own
#: list: off when a plan is made.  HEARTBEAT stays (mode and arming), COMMAND_ACK and the
#: TIMESYNC answers are not streams.  PX4's own TIMESYNC requests and PING are its link timing.
#: The second row are onboard streams PX4 SITL listed on its link (`mavlink status streams`,
#: 2026-12-24) that send only when their data exists (ESCs, a gimbal, flow, debug values): on
#: a vehicle that has it, each would take bytes and, through PX4's rate budget, slow the state.
EXTRA_STREAMS_OFF: tuple[int, ...] = tuple(
    getattr(d, f"MAVLINK_MSG_ID_{name}") for name in (
        "SYS_STATUS", "BATTERY_STATUS", "TIMESYNC", "SYSTEM_TIME", "PING", "MISSION_CURRENT",
        "CURRENT_MODE", "UTM_GLOBAL_POSITION", "WIND_COV", "NAV_CONTROLLER_OUTPUT",
        "RC_CHANNELS", "ACTUATOR_CONTROL_TARGET", "GPS2_RAW", "EFI_STATUS", "ADSB_VEHICLE",
        "COLLISION", "CAMERA_TRIGGER", "ACTUATOR_OUTPUT_STATUS", "GIMBAL_DEVICE_ATTITUDE_STATUS",
        "HYGROMETER_SENSOR", "RAW_RPM", "OPEN_DRONE_ID_BASIC_ID", "OPEN_DRONE_ID_OPERATOR_ID",
        "OPEN_DRONE_ID_ARM_STATUS",
        "MOUNT_ORIENTATION", "OBSTACLE_DISTANCE", "OPTICAL_FLOW_RAD", "DEBUG",
        "DEBUG_FLOAT_ARRAY", "DEBUG_VECT", "NAMED_VALUE_FLOAT", "GIMBAL_DEVICE_SET_ATTITUDE",
        "GIMBAL_MANAGER_STATUS", "ORBIT_EXECUTION_STATUS", "GPS_STATUS",
    ) if hasattr(d, f"MAVLINK_MSG_ID_{name}")) + (
    # not in pymavlink's dialects, by number: LINK_NODE_STATUS (8, 48 B at 1 Hz) and
    # TIME_ESTIMATE_TO_TARGET (380, 32 B at 1 Hz), both sent by PX4 SITL on its onboard link
    # (seen on the wire as ids 8 and 380); ESC_INFO (290) and ESC_STATUS (291), 10 Hz each
    8, 380, 290, 291)


def frame_bytes(msgid: int, signed: bool = False) -> int:
    """Bytes on the wire of one MAVLink 2 frame of ``msgid`` at its full payload length."""
    payload = d.mavlink_map[msgid].unpacker.size
    return FRAME_OVERHEAD_B + payload + (SIGNATURE_B if signed else 0)


class LinkBudgetError(ValueError):
    """The link cannot carry what the flight needs; the message says by how much."""


@dataclass(frozen=True, slots=True)
class DownlinkPlan:
    """Streams to ask for and to switch off, and the bytes per second they are planned at."""

    streams_us: tuple[tuple[int, int], ...]  # (msgid, interval us), the session's format
    streams_off: tuple[int, ...]
    state_hz: float  # LOCAL_POSITION_NED and ATTITUDE_QUATERNION, Hz
    uplink_bytes_s: float  # planned, B/s
    downlink_bytes_s: float  # planned, B/s
    budget_bytes_s: float  # capacity x max_share, B/s
    limited: bool  # the state rate was lowered to fit

    def as_dict(self) -> dict[str, Any]:
        return {"state_hz": self.state_hz, "uplink_bytes_s": self.uplink_bytes_s,
                "downlink_bytes_s": self.downlink_bytes_s, "budget_bytes_s": self.budget_bytes_s,
                "limited": self.limited,
                "streams_hz": {d.mavlink_map[m].msgname: 1e6 / us for m, us in self.streams_us},
                "streams_off": len(self.streams_off)}


def plan_downlink(capacity_bytes_s: float, max_share: float, state_stream_hz: float,
                  min_state_hz: float, uplink_setpoints_hz: float, timesync_period_s: float,
                  other_downlink_bytes_s: float = 0.0, signed: bool = False,
                  echo_hz: float = ECHO_HZ) -> DownlinkPlan:
    """The plan for a link of ``capacity_bytes_s`` (> 0) of which ``max_share`` may be used,
    ATTITUDE_TARGET (the setpoint echo, companion/flight/delivery.py) at ``echo_hz``.

    Raises LinkBudgetError when even ``min_state_hz`` does not fit.
    """
    if not capacity_bytes_s > 0 or not 0 < max_share <= 1 or not echo_hz > 0:
        raise ValueError("plan_downlink needs capacity_bytes_s > 0, max_share in (0, 1] "
                         "and echo_hz > 0")
    status_hz = {**STATUS_HZ, d.MAVLINK_MSG_ID_ATTITUDE_TARGET: echo_hz}

    def fb(msgid: int) -> int:
        return frame_bytes(msgid, signed)

    ts_hz = 1.0 / timesync_period_s if timesync_period_s > 0 else 0.0
    hb = d.MAVLINK_MSG_ID_HEARTBEAT
    uplink = fb(hb) + ts_hz * fb(d.MAVLINK_MSG_ID_TIMESYNC) \
        + uplink_setpoints_hz * fb(d.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)
    # PX4's TIMESYNC answer carries two more bytes (target_system/component) than this dialect
    fixed_down = fb(hb) + ts_hz * (fb(d.MAVLINK_MSG_ID_TIMESYNC) + 2) + other_downlink_bytes_s \
        + sum(hz * fb(m) for m, hz in status_hz.items())
    per_state = sum(fb(m) for m in STATE_STREAMS)
    budget = capacity_bytes_s * max_share
    room_hz = (budget - uplink - fixed_down) / per_state
    if room_hz < min_state_hz - 1e-9:
        need = uplink + fixed_down + min_state_hz * per_state
        raise LinkBudgetError(
            f"link budget too small: {budget:.0f} B/s ({max_share:g} of {capacity_bytes_s:.0f}) "
            f"but the flight needs {need:.0f} B/s with state at {min_state_hz:g} Hz "
            f"(uplink {uplink:.0f}, fixed downlink {fixed_down:.0f}, {per_state} B per state pair)")
    state_hz = min(state_stream_hz, room_hz)
    if state_hz < state_stream_hz:  # a whole number of microseconds, rounded down in rate
        state_hz = 1e6 / math.ceil(1e6 / state_hz)
    state_us = round(1e6 / state_hz)
    streams = tuple((m, state_us) for m in STATE_STREAMS) + tuple(
        (m, round(1e6 / hz)) for m, hz in status_hz.items())
    wanted = {m for m, _ in streams}
    off = tuple(dict.fromkeys(m for m in (*DEFAULT_STREAMS_OFF, *EXTRA_STREAMS_OFF)
                              if m not in wanted))
    return DownlinkPlan(streams, off, 1e6 / state_us, uplink,
                        fixed_down + (1e6 / state_us) * per_state, budget,
                        state_hz < state_stream_hz)


def reserved_setpoints_hz(transmit: str, periodic_hz: float, configured_hz: float) -> float:
    """Setpoints per second the uplink is planned for: configured, else the periodic rate, else
    12/s (event-triggered flights measured 5-10/s on the mock, keep-alives and resends on top)."""
    if configured_hz > 0:
        return configured_hz
    return periodic_hz if transmit == "periodic" else 12.0
