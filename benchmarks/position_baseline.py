"""The baseline of issue 8: position setpoints streamed to the autopilot's own controller.

What MAVSDK's offboard examples do: SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED,
type_mask position only) of the target's *reported* position plus the offset, streamed at a
fixed rate to PX4's (here the mock's PX4-like) position -> velocity -> attitude -> rate cascade.
A small pymavlink client (``pymavlink.dialects.v20.common``, MAVLink 2), no companion code on the
control path: heartbeat 1 Hz, setpoints for 1 s, DO_SET_MODE (1, 6, 0) OFFBOARD, arm, take off
to ``takeoff_alt_m`` by the setpoints themselves, track for ``duration_s``, DO_SET_MODE AUTO.LAND
(1, 4, 6), wait for the disarm.

Two sources of the path: the moving target's reports (FOLLOW_TARGET projected about
GPS_GLOBAL_ORIGIN, or LOCAL_POSITION_NED already in the local frame, as ``sitl-mock
--target-message local_position_ned`` sends over a narrow radio), or, with ``builtin`` (a
``[reference]`` config section), the paper's (40) computed here at the autopilot's time ``t``
(time_boot_ms, s): exactly the path ``companion run --reference builtin`` tracks
(companion.sim.reference.paper_reference), so the two fly the same p_d(t) on a real PX4 that
has no target.

Every rate and timeout is on the autopilot's clock (``time_boot_ms`` of its telemetry), so
a mock at ``--speed N`` gets a 20 Hz stream of *its* seconds.  Every frame received and sent goes
to a ``.tlog`` (8-byte big-endian UNIX microsecond stamp + frame, as MAVProxy writes it); a small
``.jsonl`` sidecar beside it lists the frames sent (``{"k":"tx", "tlog_index": i, ...}``), so
``companion.flightlog.linkbudget.report`` tells the directions apart.

Run alone against a mock on free ports, or against an autopilot already running (a PX4 SITL:
it sends to 14540 and listens on 14580), flying the builtin reference of a config::

    python benchmarks/position_baseline.py --duration 20 --speed 2
    python benchmarks/position_baseline.py --listen 14540 --send 14580 --reference builtin \
        --config configs/px4_sitl.toml --duration 20 --out DIR
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from companion.config import ReferenceConfig  # noqa: E402
from companion.link.events import GeoPoint  # noqa: E402
from companion.link.geo import LocalTangentPlane  # noqa: E402
from companion.sim.reference import paper_reference  # noqa: E402

Vec3 = tuple[float, float, float]

AUTOPILOT = (1, 1)  # system, component of the autopilot
TARGET_SYSID = 2  # the moving target's system id (mock default, configs/mock_case2.toml)
OUR_IDS = (1, 191)  # system, component we send as (MAV_COMP_ID_ONBOARD_COMPUTER... as the companion)
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND = 4, 6
# position only: ignore velocity (8|16|32), acceleration (64|128|256), yaw (1024), yaw rate (2048)
TYPE_MASK_POSITION_ONLY = 0b1101_1111_1000  # 3576
# position + velocity feed-forward: ignore acceleration, yaw and yaw rate (the ``velocity_ff`` extra)
TYPE_MASK_POSITION_VELOCITY = 0b1101_1100_0000  # 3520
FF_WINDOW_S = 0.5  # velocity feed-forward: quadratic least-squares fit over the reports of this window, s
ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128
# the autopilot's clock: time_boot_ms of its timed telemetry (ATTITUDE is the fastest, 100 Hz)
CLOCK_MESSAGES = frozenset({"ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"})


@dataclass
class BaselineResult:
    """What one flight of the baseline did; times are the autopilot's (s since its boot)."""

    ok: bool
    reason: str
    tlog: str
    sidecar: str
    track_start_s: float | None = None
    track_end_s: float | None = None
    setpoints_sent: int = 0
    setpoints_in_track: int = 0
    reports_used: int = 0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class _Recorder:
    """tlog + tx sidecar writer; ``index`` counts the frames in the tlog."""

    def __init__(self, tlog: BinaryIO, side: Any) -> None:
        self.tlog, self.side, self.index = tlog, side, 0

    def frame(self, buf: bytes) -> int:
        self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + buf)
        self.index += 1
        return self.index - 1

    def tx(self, buf: bytes, msgid: int, cause: str) -> None:
        i = self.frame(buf)
        self.side.write(json.dumps({"k": "tx", "t": time.time(), "cause": cause, "msgid": msgid,
                                    "tlog_index": i}, separators=(",", ":")) + "\n")

    def note(self, **rec: Any) -> None:
        self.side.write(json.dumps({"k": "event", "t": time.time(), **rec},
                                   separators=(",", ":")) + "\n")


def fly(listen_port: int, send_port: int, duration_s: float, tlog_path: Path, *,
        offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0), rate_hz: float = 20.0,
        takeoff_alt_m: float = 2.0, climb_timeout_s: float = 15.0, land_timeout_s: float = 30.0,
        wall_timeout_s: float = 300.0, host: str = "127.0.0.1",
        velocity_ff: bool = False, builtin: ReferenceConfig | None = None) -> BaselineResult:
    """Fly one baseline flight against an autopilot that sends to ``host:listen_port`` and
    listens on ``host:send_port``; blocks until landed and disarmed (or a timeout).

    ``builtin``: stream (40) of this ``[reference]`` at the autopilot's time instead of the
    target's reports (+ ``offset_ned_m`` either way).  ``velocity_ff``: not what the issue's
    baseline does (position only); also send the target's velocity as the cascade's velocity
    feed-forward (a stronger position client, for comparison): the slope of a quadratic fit to
    the last ``FF_WINDOW_S`` of reports, or with ``builtin`` the exact derivative of (40)."""
    tlog_path = Path(tlog_path)
    side_path = tlog_path.with_suffix(".jsonl")
    mav = mavlink.MAVLink(None, srcSystem=OUR_IDS[0], srcComponent=OUR_IDS[1])
    mav.robust_parsing = True
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, listen_port))
    sock.settimeout(0.02)
    dest = (host, send_port)
    period_s = 1.0 / rate_hz
    res = BaselineResult(False, "", str(tlog_path), str(side_path))

    with open(tlog_path, "wb") as tlog, open(side_path, "w", encoding="utf-8") as side:
        rec = _Recorder(tlog, side)

        def send(msg: Any, cause: str) -> None:
            buf = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256  # pack() does not advance seq; send() would
            sock.sendto(buf, dest)
            rec.tx(buf, msg.get_msgId(), cause)

        def command(cmd: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0) -> None:
            send(mavlink.MAVLink_command_long_message(AUTOPILOT[0], AUTOPILOT[1], cmd, 0,
                                                      p1, p2, p3, 0.0, 0.0, 0.0, 0.0), "command")

        def setpoint(t_s: float, p: tuple[float, float, float], cause: str,
                     v: tuple[float, float, float] | None = None) -> None:
            mask = TYPE_MASK_POSITION_ONLY if v is None else TYPE_MASK_POSITION_VELOCITY
            vx, vy, vz = v if v is not None else (0.0, 0.0, 0.0)
            send(mavlink.MAVLink_set_position_target_local_ned_message(
                int(t_s * 1000) & 0xFFFFFFFF, AUTOPILOT[0], AUTOPILOT[1],
                mavlink.MAV_FRAME_LOCAL_NED, mask,
                p[0], p[1], p[2], vx, vy, vz, 0.0, 0.0, 0.0, 0.0, 0.0), cause)
            res.setpoints_sent += 1
            if cause == "track":
                res.setpoints_in_track += 1

        plane: LocalTangentPlane | None = None
        t_v: float | None = None  # autopilot time of the newest timed telemetry, s
        p_v = (0.0, 0.0, 0.0)
        target: Vec3 | None = None
        target_v: Vec3 | None = None  # builtin: d/dt of (40) at t, m/s
        history: list[tuple[float, tuple[float, float, float]]] = []  # (report time s, NED m)
        custom_mode, armed, ap_heard = 0, False, False
        phase = "wait"
        t_phase = 0.0
        hold = (0.0, 0.0, -takeoff_alt_m)
        last_sp = last_hb = last_cmd = -math.inf
        wall_end = time.monotonic() + wall_timeout_s
        last_hb_wall = -math.inf

        def due(t: float) -> bool:
            """A setpoint is due at autopilot time ``t``: every ``period_s`` on average (the
            next due time advances by the period, so telemetry ticks of 8-12 ms, as PX4's,
            do not round 50 ms up to 60 ms; after a gap of two periods it restarts at ``t``)."""
            nonlocal last_sp
            if t - last_sp < period_s - 1e-9:
                return False
            last_sp = last_sp + period_s if t - last_sp < 2.0 * period_s else t
            return True

        def go(name: str, t: float) -> None:
            nonlocal phase, t_phase
            phase, t_phase = name, t
            rec.note(kind="phase", phase=name, t_s=t)

        try:
            while True:
                if time.monotonic() > wall_end:
                    res.reason = f"wall-clock timeout in phase {phase}"
                    if phase == "wait":  # say what it was waiting for
                        res.reason += (f" (autopilot HEARTBEAT heard: {'yes' if ap_heard else 'no'}"
                                       f", timed telemetry: {'yes' if t_v is not None else 'no'}")
                        if builtin is None:
                            res.reason += (", GPS_GLOBAL_ORIGIN to place the target's reports: "
                                           + ("yes" if plane is not None else "no")
                                           + ", a placed target report: "
                                           + ("yes" if target is not None else "no"))
                        res.reason += ")"
                    break
                # before the autopilot clock is known, heartbeat on the wall clock
                if t_v is None and time.monotonic() - last_hb_wall >= 1.0:
                    last_hb_wall = time.monotonic()
                    send(mavlink.MAVLink_heartbeat_message(
                        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                        0, 0, mavlink.MAV_STATE_ACTIVE, 3), "heartbeat")
                try:
                    data = sock.recv(4096)
                except (TimeoutError, socket.timeout):
                    continue
                new_time = False
                for msg in mav.parse_buffer(data) or []:
                    rec.frame(msg.get_msgbuf())
                    src = (msg.get_srcSystem(), msg.get_srcComponent())
                    name = msg.get_type()
                    if src == AUTOPILOT:
                        if name == "HEARTBEAT":
                            ap_heard = True
                            custom_mode = msg.custom_mode
                            armed = bool(msg.base_mode & ARMED_FLAG)
                        elif name == "GPS_GLOBAL_ORIGIN" and plane is None:
                            plane = LocalTangentPlane.at(GeoPoint(
                                msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3))
                        elif name == "LOCAL_POSITION_NED":
                            p_v = (msg.x, msg.y, msg.z)
                        if name in CLOCK_MESSAGES:
                            t_new = msg.time_boot_ms / 1000.0
                            if t_v is None or t_new > t_v:
                                t_v, new_time = t_new, True
                        elif name == "COMMAND_ACK" and msg.result != mavlink.MAV_RESULT_ACCEPTED:
                            res.notes.append(f"command {msg.command} result {msg.result}")
                    elif msg.get_srcSystem() == TARGET_SYSID and (
                            (name == "FOLLOW_TARGET" and plane is not None)
                            or name == "LOCAL_POSITION_NED"):
                        if name == "FOLLOW_TARGET":
                            target = plane.to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt)
                            t_report = msg.timestamp / 1000.0
                        else:  # already in the vehicle's local NED frame (no origin needed)
                            target, t_report = (msg.x, msg.y, msg.z), msg.time_boot_ms / 1000.0
                        if velocity_ff:
                            history.append((t_report, target))
                            while history and history[0][0] < history[-1][0] - FF_WINDOW_S:
                                history.pop(0)
                        if phase == "track":
                            res.reports_used += 1
                if not new_time or t_v is None:
                    continue
                t = t_v
                if builtin is not None:
                    target, target_v = paper_reference(builtin, t), _builtin_velocity(builtin, t)
                if t - last_hb >= 1.0:
                    last_hb = t
                    send(mavlink.MAVLink_heartbeat_message(
                        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                        0, 0, mavlink.MAV_STATE_ACTIVE, 3), "heartbeat")
                main_mode = (custom_mode >> 16) & 0xFF
                sub_mode = (custom_mode >> 24) & 0xFF
                if phase == "wait":
                    if ap_heard and (plane is not None or builtin is not None
                                     or target is not None):
                        hold = (p_v[0], p_v[1], p_v[2] - takeoff_alt_m)
                        go("entry", t)
                    else:
                        continue
                if phase in ("entry", "offboard", "arming", "climb"):
                    if due(t):
                        setpoint(t, hold, phase)
                    if phase == "entry" and t - t_phase >= 1.0:
                        go("offboard", t)
                        last_cmd = -math.inf
                    if phase == "offboard":
                        if main_mode == PX4_MAIN_OFFBOARD:
                            go("arming", t)
                            last_cmd = -math.inf
                        elif t - last_cmd >= 1.0:
                            last_cmd = t
                            command(mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0)
                    if phase == "arming":
                        if armed:
                            go("climb", t)
                        elif t - last_cmd >= 1.0:
                            last_cmd = t
                            command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    if phase == "climb":
                        if p_v[2] <= hold[2] + 0.1 and target is not None:
                            go("track", t)
                            res.track_start_s = t
                            last_sp = -math.inf
                        elif t - t_phase > climb_timeout_s:
                            res.reason = "did not reach the take-off altitude"
                            go("landing", t)
                    if phase in ("offboard", "arming", "climb") and t - t_phase > 20.0:
                        res.reason = f"stuck in phase {phase}"
                        break
                    if phase != "track":
                        continue
                if phase == "track":
                    if not armed or main_mode != PX4_MAIN_OFFBOARD:
                        res.reason = f"left OFFBOARD while tracking (mode {main_mode}.{sub_mode})"
                        res.track_end_s = t
                        break
                    if t - res.track_start_s >= duration_s:  # type: ignore[operator]
                        res.track_end_s = t
                        go("landing", t)
                        last_cmd = -math.inf
                    elif target is not None and due(t):
                        setpoint(t, (target[0] + offset_ned_m[0], target[1] + offset_ned_m[1],
                                     target[2] + offset_ned_m[2]), "track",
                                 (target_v if builtin is not None else _velocity(history))
                                 if velocity_ff else None)
                        continue
                if phase == "landing":
                    if not armed:
                        res.ok = not res.reason
                        res.reason = res.reason or "landed and disarmed"
                        go("done", t)
                        break
                    if not (main_mode == PX4_MAIN_AUTO and sub_mode == PX4_SUB_AUTO_LAND) \
                            and t - last_cmd >= 1.0:
                        last_cmd = t
                        command(mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
                    if t - t_phase > land_timeout_s:
                        res.reason = "no disarm after AUTO.LAND"
                        break
        finally:
            sock.close()
    return res


def _builtin_velocity(cfg: ReferenceConfig, t_s: float) -> Vec3:
    """d/dt of (40) at ``t_s``: [cos t, -sin t, z_sign 0.5 cos t], m/s."""
    c = math.cos(t_s)
    return c, -math.sin(t_s), cfg.z_sign * 0.5 * c


def _velocity(history: list[tuple[float, tuple[float, float, float]]]
              ) -> tuple[float, float, float] | None:
    """Slope at the newest report of a quadratic least-squares fit per axis (m/s), or None."""
    if len(history) < 4:
        return None
    import numpy as np

    t = np.array([h[0] for h in history]) - history[-1][0]
    p = np.array([h[1] for h in history])  # shape (k, 3)
    coef = np.polyfit(t, p, 2)  # shape (3, 3): rows t^2, t, 1
    return float(coef[1, 0]), float(coef[1, 1]), float(coef[1, 2])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="tracking time, s")
    ap.add_argument("--speed", type=float, default=2.0, help="mock --speed")
    ap.add_argument("--seed", type=int, default=1, help="mock --seed")
    ap.add_argument("--rate", type=float, default=20.0, help="setpoint rate, Hz (autopilot time)")
    ap.add_argument("--velocity-ff", action="store_true",
                    help="also send the target's velocity as feed-forward (not the issue's baseline)")
    ap.add_argument("--reference", choices=("target", "builtin"), default="target",
                    help="the target's FOLLOW_TARGET reports, or (40) of --config's [reference] "
                         "at the autopilot's time")
    ap.add_argument("--config", type=Path, default=None,
                    help="companion config: [reference], flight.reference_offset_ned_m and "
                         "flight.takeoff_altitude_m (default: no offset, 2 m, (40) at altitude)")
    ap.add_argument("--listen", type=int, default=None, metavar="PORT",
                    help="fly an autopilot already running that sends here (PX4 SITL: 14540) "
                         "instead of a fresh mock")
    ap.add_argument("--send", type=int, default=14580, metavar="PORT",
                    help="with --listen: the port the autopilot listens on (PX4 SITL: 14580)")
    ap.add_argument("--stem", default=None, help="file name stem of the .tlog / .jsonl")
    ap.add_argument("--wall-timeout", type=float, default=300.0, help="give up after this, wall s")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "compare")
    args = ap.parse_args(argv)
    offset: Vec3 = (0.0, 0.0, 0.0)
    takeoff_alt_m = 2.0
    ref = ReferenceConfig(kind="paper40", z_sign=-1.0, offset_ned_m=(0.0, 0.0, 0.0))
    if args.config is not None:
        from companion.config import load_config

        cfg = load_config(args.config)
        o = cfg.flight.reference_offset_ned_m
        offset, takeoff_alt_m, ref = (o[0], o[1], o[2]), cfg.flight.takeoff_altitude_m, cfg.reference
    builtin = ref if args.reference == "builtin" else None
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.stem or "position-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    kw: dict[str, Any] = {"offset_ned_m": offset, "rate_hz": args.rate, "takeoff_alt_m": takeoff_alt_m,
                          "velocity_ff": args.velocity_ff, "builtin": builtin,
                          "wall_timeout_s": args.wall_timeout}
    if args.listen is not None:
        res = fly(args.listen, args.send, args.duration, args.out / f"{stem}.tlog", **kw)
    else:
        from sitl_mock.launch import start_mock

        truth = args.out / f"{stem}.truth.jsonl"
        mock = start_mock("--speed", f"{args.speed:g}", "--seed", str(args.seed), "--truth",
                          str(truth), "--target-rate", "20", "--target-noise", "0.005")
        try:
            res = fly(mock.onboard_remote, mock.onboard_port, args.duration,
                      args.out / f"{stem}.tlog", **kw)
        finally:
            mock.stop()
    print(json.dumps(res.as_dict(), indent=1))
    return 0 if res.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
