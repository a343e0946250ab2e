"""Synthetic flights for the identification tests: known delay and lag, exact responses."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

FINE_S = 0.0001  # s, the simulation's own step (10x finer than any grid the fit uses)


def doublet_command(t_s: np.ndarray, starts_s: tuple[float, ...], half_s: float,
                    amplitude: float) -> np.ndarray:
    """1-2-1 doublets (+A for T, -A for 2T, +A for T) starting at ``starts_s``."""
    u = np.zeros_like(t_s)
    for t0 in starts_s:
        x = (t_s - t0) / half_s
        u += np.where((x >= 0) & (x < 1), amplitude, 0.0)
        u += np.where((x >= 1) & (x < 3), -amplitude, 0.0)
        u += np.where((x >= 3) & (x < 4), amplitude, 0.0)
    return u


def respond(t_cmd_s: np.ndarray, u_cmd: np.ndarray, t_meas_s: np.ndarray, delay_s: float,
            tau_s: float, gain: float = 1.0, offset: float = 0.0) -> np.ndarray:
    """y(t) = gain * lag_tau(u held)(t - delay) + offset at ``t_meas_s``, integrated on a
    0.1 ms grid (the command held between its times, starting at rest at u[0])."""
    t0 = min(t_cmd_s[0], t_meas_s[0]) - delay_s - 1.0
    t_fine = np.arange(t0, t_meas_s[-1] + FINE_S, FINE_S)
    idx = np.searchsorted(t_cmd_s, t_fine - delay_s, side="right") - 1
    u = np.where(idx >= 0, u_cmd[np.clip(idx, 0, None)], u_cmd[0])
    a = float(np.exp(-FINE_S / tau_s)) if tau_s > 0 else 0.0
    # x[k] = a x[k-1] + (1 - a) u[k-1]: exact for an input held over each fine step
    x = lfilter([0.0, 1.0 - a], [1.0, -a], u - u[0]) + u[0]
    return gain * np.interp(t_meas_s, t_fine, x) + offset


# ---------------------------------------------------------------- a whole synthetic flight
def _quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return (float(cr * cp * cy + sr * sp * sy), float(sr * cp * cy - cr * sp * sy),
            float(cr * sp * cy + sr * cp * sy), float(cr * cp * sy - sr * sp * cy))


def write_synthetic_tlog(path, *, delay_s: float = 0.04, tau_s: float = 0.06,
                         speed: float = 4.0, hover: float = 0.49, thrust_delay_s: float = 0.0,
                         thrust_tau_s: float = 0.05, excite: bool = True, seed: int = 0,
                         arm_s: float = 3.0, duration_s: float = 30.0) -> None:
    """A flight as ``companion run`` records it (the recorder's own tlog writer), with a vehicle
    whose body rates follow the command after ``delay_s`` with a lag ``tau_s`` and whose vertical
    acceleration is g / hover x cos(tilt) x thrust (after its own delay and lag) - g.

    Autopilot (1, 1) state at 100 Hz of its clock, received ``speed`` times faster than the wall
    clock with 0.3-1.5 ms of latency; the companion (1, 191) answers each sample 0.4 ms later with
    a SET_ATTITUDE_TARGET (doublets on each axis when ``excite``).  Disarmed on the ground until
    ``arm_s``, then armed, OFFBOARD, in the air at 2 m."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mav

    from companion.flightlog.recorder import open_recorder

    rng = np.random.default_rng(seed)
    g = 9.81
    k_acc = g / hover
    dt = 0.01
    t = np.arange(0.0, duration_s, dt)
    amp = 0.5 if excite else 0.0
    starts = tuple(arm_s + 2.0 + 3.0 * k for k in range(8))
    cmd_w = np.stack([doublet_command(t, starts[0::3], 0.15, amp),
                      doublet_command(t, starts[1::3], 0.15, amp),
                      doublet_command(t, starts[2::3], 0.2, amp)], axis=1)
    cmd_u = hover + doublet_command(t, starts[1::2], 0.2, 0.06 if excite else 0.0)
    flying = t >= arm_s
    cmd_w[~flying] = 0.0
    cmd_u[~flying] = 0.0
    # commands take effect from the sample they answer (+ the delay), measured at sample times
    t_cmd = t + 0.0015
    w_meas = np.stack([respond(t_cmd, cmd_w[:, i], t, delay_s, tau_s) for i in range(3)], axis=1)
    w_meas[~flying] = 0.0
    roll = np.cumsum(w_meas[:, 0]) * dt
    pitch = np.cumsum(w_meas[:, 1]) * dt
    yaw = np.cumsum(w_meas[:, 2]) * dt
    r33 = np.cos(roll) * np.cos(pitch)
    thr = respond(t_cmd, np.where(flying, cmd_u, hover), t, thrust_delay_s, thrust_tau_s)
    a_up = np.where(flying, k_acc * r33 * thr - g, 0.0)
    v_up = np.cumsum(a_up) * dt
    z = np.where(flying, -2.0 - np.cumsum(v_up) * dt, 0.0)
    # the (lagged) thrust response starts at hover, so a_up ~ 0 and z stays near -2 in the air

    conn = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    comp = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    wall0 = 1.8e9
    rec = open_recorder(path)
    seq: list[tuple[float, bytes]] = []
    for k, tk in enumerate(t):
        boot_ms = int(round(tk * 1000))
        w_rx = wall0 + tk / speed + rng.uniform(0.0003, 0.0015)
        q = _quat_from_euler(roll[k], pitch[k], yaw[k])
        att = mav.MAVLink_attitude_quaternion_message(boot_ms, *q, *w_meas[k], [0, 0, 0, 0])
        pos = mav.MAVLink_local_position_ned_message(boot_ms, 0.0, 0.0, z[k], 0.0, 0.0, -v_up[k])
        seq += [(w_rx, att.pack(conn)), (w_rx + 1e-5, pos.pack(conn))]
        if k % 100 == 0:
            armed = tk >= arm_s
            hb = mav.MAVLink_heartbeat_message(2, 12, 129 if armed else 1,
                                               (6 if armed else 4) << 16, 4, 3)
            seq.append((w_rx + 2e-5, hb.pack(conn)))
            ext = mav.MAVLink_extended_sys_state_message(0, 2 if armed else 1)
            seq.append((w_rx + 3e-5, ext.pack(conn)))
        sat = mav.MAVLink_set_attitude_target_message(
            boot_ms, 1, 1, 128, [1, 0, 0, 0], *cmd_w[k], float(cmd_u[k]))
        seq.append((w_rx + 0.0004, sat.pack(comp)))
        if k % 100 == 50:
            ghb = mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
            seq.append((w_rx + 0.0005, ghb.pack(comp)))
    for w_s, frame in sorted(seq, key=lambda x: x[0]):
        rec.record_frame(frame, "rx", t_unix_s=w_s)
    rec.close()
