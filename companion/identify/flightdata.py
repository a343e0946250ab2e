"""What an identification needs from a recorded flight (a ``.tlog``), as plain arrays.

A tlog (MAVProxy / pymavlink format, what ``companion run`` writes: 8-byte big-endian UNIX
microsecond stamp + one raw MAVLink frame per record) holds both directions.  From it:

* the autopilot's state samples, each with its receive stamp (wall clock, s) and its own
  ``time_boot_ms`` (autopilot clock, s): body rates and attitude from ATTITUDE_QUATERNION (31)
  or ATTITUDE (30), whichever has more samples; position and velocity from
  LOCAL_POSITION_NED (32);
* the body-rate + thrust setpoints sent (SET_ATTITUDE_TARGET, 82), with their send stamps
  (wall clock, s): the commanded rates only where the type_mask does not ignore them;
* the autopilot's HEARTBEATs (armed flag, PX4 main mode) and EXTENDED_SYS_STATE
  (landed state), with their receive stamps, to tell when the setpoints were in effect.

The records are found with the fast scanner of :mod:`companion.flightlog.tlog` (CRC-checked, defects
skipped) and only the frames of those message ids are decoded (pymavlink's generated dialect,
no socket).  The autopilot is the source (system, component) of most attitude frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as _dialect

from companion.flightlog.tlog import resolve_tlog, scan_tlog

MSG_HEARTBEAT = 0
MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_SET_ATTITUDE_TARGET = 82
MSG_EXTENDED_SYS_STATE = 245
MAV_AUTOPILOT_INVALID = 8
TYPE_MASK_IGNORE_RATES = 0b111  # bits 0..2: body roll / pitch / yaw rate ignored
TYPE_MASK_IGNORE_THRUST = 0b1000000  # bit 6


@dataclass(frozen=True, slots=True)
class FlightData:
    """Arrays of one flight, each sorted by its wall stamp; shapes (n,) or (n, 3).

    ``*_wall_s``: UNIX time the companion received / sent the frame, s.
    ``*_boot_s``: the autopilot's ``time_boot_ms`` / 1000 of the sample, s.
    """

    source: str
    autopilot: tuple[int, int]  # (system, component)
    rate_source: str  # "ATTITUDE_QUATERNION" or "ATTITUDE"
    att_wall_s: np.ndarray
    att_boot_s: np.ndarray
    omega_frd_rad_s: np.ndarray  # (n, 3) measured body rates (roll, pitch, yaw rate)
    r33: np.ndarray  # (n,) cos(roll) cos(pitch): vertical component of the body z axis
    tilt_rad: np.ndarray  # (n,) angle between body z and the vertical
    pos_wall_s: np.ndarray
    pos_boot_s: np.ndarray
    p_ned_m: np.ndarray  # (n, 3)
    v_ned_m_s: np.ndarray  # (n, 3)
    cmd_wall_s: np.ndarray
    cmd_omega_frd_rad_s: np.ndarray  # (n, 3); NaN where the type_mask ignores the rates
    cmd_thrust_norm: np.ndarray  # (n,); NaN where the type_mask ignores thrust
    hb_wall_s: np.ndarray
    hb_armed: np.ndarray  # bool
    hb_main_mode: np.ndarray  # int: PX4 main mode ((custom_mode >> 16) & 0xFF), 6 = OFFBOARD
    landed_wall_s: np.ndarray
    landed_state: np.ndarray  # int: MAV_LANDED_STATE (2 = in air)
    frames_undecodable: int = 0


def _r33_tilt_from_q(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R[2,2], tilt) of quaternions (n, 4) wxyz, body FRD to NED."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    norm = np.maximum(w * w + x * x + y * y + z * z, 1e-12)
    r33 = (w * w - x * x - y * y + z * z) / norm
    return r33, np.arccos(np.clip(r33, -1.0, 1.0))


def read_flight(flight: str | Path) -> FlightData:
    """Read the tlog FLIGHT (a file, or a directory holding tlogs: the newest).

    Raises ValueError with one line when the file cannot be read or holds no attitude stream.
    """
    path = resolve_tlog(flight)
    scan = scan_tlog(path)
    wanted = np.isin(scan.msgid, (MSG_HEARTBEAT, MSG_ATTITUDE, MSG_ATTITUDE_QUATERNION,
                                  MSG_LOCAL_POSITION_NED, MSG_SET_ATTITUDE_TARGET,
                                  MSG_EXTENDED_SYS_STATE))
    att_src = np.isin(scan.msgid, (MSG_ATTITUDE, MSG_ATTITUDE_QUATERNION))
    if not att_src.any():
        raise ValueError(f"{path}: no ATTITUDE / ATTITUDE_QUATERNION frames (no telemetry recorded?)")
    pairs, counts = np.unique(np.stack([scan.sysid[att_src], scan.compid[att_src]], axis=1),
                              axis=0, return_counts=True)
    ap_sys, ap_comp = (int(v) for v in pairs[int(np.argmax(counts))])
    mav = _dialect.MAVLink(None)
    bad = 0
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in
                                                ("att30", "att31", "pos", "cmd", "hb", "ext")}
    for i in np.flatnonzero(wanted):
        mid, sysid, compid = int(scan.msgid[i]), int(scan.sysid[i]), int(scan.compid[i])
        from_ap = sysid == ap_sys and compid == ap_comp
        if mid != MSG_SET_ATTITUDE_TARGET and not from_ap:
            continue
        try:
            m = mav.decode(bytearray(scan.frame(int(i))))
        except Exception:  # noqa: BLE001 - pymavlink raises many kinds; count, never crash
            bad += 1
            continue
        t = int(scan.t_us[i]) * 1e-6
        if mid == MSG_ATTITUDE_QUATERNION:
            rows["att31"].append((t, m.time_boot_ms * 1e-3, m.rollspeed, m.pitchspeed, m.yawspeed,
                                  m.q1, m.q2, m.q3, m.q4))
        elif mid == MSG_ATTITUDE:
            cr, sr = math.cos(m.roll / 2), math.sin(m.roll / 2)
            cp, sp = math.cos(m.pitch / 2), math.sin(m.pitch / 2)
            cy, sy = math.cos(m.yaw / 2), math.sin(m.yaw / 2)
            q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                 cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
            rows["att30"].append((t, m.time_boot_ms * 1e-3, m.rollspeed, m.pitchspeed, m.yawspeed,
                                  *q))
        elif mid == MSG_LOCAL_POSITION_NED:
            rows["pos"].append((t, m.time_boot_ms * 1e-3, m.x, m.y, m.z, m.vx, m.vy, m.vz))
        elif mid == MSG_SET_ATTITUDE_TARGET:
            if m.target_system not in (0, ap_sys):
                continue
            nan = float("nan")
            rates = (nan, nan, nan) if m.type_mask & TYPE_MASK_IGNORE_RATES else \
                (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
            thrust = nan if m.type_mask & TYPE_MASK_IGNORE_THRUST else m.thrust
            rows["cmd"].append((t, *rates, thrust))
        elif mid == MSG_HEARTBEAT:
            if m.autopilot == MAV_AUTOPILOT_INVALID:
                continue
            rows["hb"].append((t, float(bool(m.base_mode & 128)), float((m.custom_mode >> 16) & 0xFF)))
        elif mid == MSG_EXTENDED_SYS_STATE:
            rows["ext"].append((t, float(m.landed_state)))
    use31 = len(rows["att31"]) >= len(rows["att30"])
    att = _array(rows["att31"] if use31 else rows["att30"], 9)
    if att.shape[0] == 0:
        raise ValueError(f"{path}: no decodable attitude frames from {ap_sys}/{ap_comp}")
    pos, cmd, hb, ext = _array(rows["pos"], 8), _array(rows["cmd"], 5), _array(rows["hb"], 3), \
        _array(rows["ext"], 2)
    r33, tilt = _r33_tilt_from_q(att[:, 5:9])
    return FlightData(
        source=str(path), autopilot=(ap_sys, ap_comp),
        rate_source="ATTITUDE_QUATERNION" if use31 else "ATTITUDE",
        att_wall_s=att[:, 0], att_boot_s=att[:, 1], omega_frd_rad_s=att[:, 2:5], r33=r33,
        tilt_rad=tilt, pos_wall_s=pos[:, 0], pos_boot_s=pos[:, 1], p_ned_m=pos[:, 2:5],
        v_ned_m_s=pos[:, 5:8], cmd_wall_s=cmd[:, 0], cmd_omega_frd_rad_s=cmd[:, 1:4],
        cmd_thrust_norm=cmd[:, 4], hb_wall_s=hb[:, 0], hb_armed=hb[:, 1] > 0.5,
        hb_main_mode=hb[:, 2].astype(np.int64), landed_wall_s=ext[:, 0],
        landed_state=ext[:, 1].astype(np.int64), frames_undecodable=bad,
    )


def _array(rows: list[tuple[float, ...]], width: int) -> np.ndarray:
    """Rows as a float array (n, width), stably sorted by the first column (the stamp)."""
    a = np.asarray(rows, dtype=float).reshape(-1, width)
    return a[np.argsort(a[:, 0], kind="stable")]
