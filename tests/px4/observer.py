"""A passive observer of PX4's GCS link: what PX4 says about its mode and arming, as JSON lines.

Run inside the namespace of a PX4 SITL (tests/px4/sitl.py ``Px4Run.observer``)::

    python -m tests.px4.observer --out obs.jsonl [--px4-port 18570] [--truth-hz 50]

It binds 14550 (where PX4 SITL sends its GCS link), sends no HEARTBEAT (so PX4 never counts a
ground station that could change its failsafes), and asks PX4 with SET_MESSAGE_INTERVAL for
CURRENT_MODE and LOCAL_POSITION_NED at ``--mode-hz`` (HEARTBEAT is fixed at 1 Hz: a mode change
is seen within 1 / mode-hz of autopilot time instead of up to a second late) and, with
``--truth-hz``, SIH's ground truth HIL_STATE_QUATERNION.  Each line is flushed as written:

    {"k": "hb", "wall_s", "t_ms", "boot", "custom_mode", "mode", "armed"}      every HEARTBEAT
    {"k": "mode", "wall_s", "t_ms", "boot", "custom_mode", "mode", "intended"}  CURRENT_MODE changes
    {"k": "lpn", "wall_s", "t_ms", "boot", "x", "y", "z", "vz"}                every 100 ms of t_ms
    {"k": "truth", "wall_s", "time_usec", "boot", "lat_e7", "lon_e7", "alt_mm", "v_cm_s", "q"}
    {"k": "text", "wall_s", "t_ms", "boot", "severity", "text"}                STATUSTEXT
    {"k": "rates_sp", "wall_s", "t_ms", "boot", "rates"}                       ATTITUDE_TARGET's
        body rates when they change: PX4's echo of the newest rate setpoint it took (the stream
        is asked for at ``--mode-hz`` too), so when PX4 *received* the last setpoint shows
    {"k": "ack", "wall_s", "t_ms", "boot", "command", "result"}                answers to our requests
    {"k": "reboot", "wall_s", "t_ms", "boot", "before_ms"}                    time_boot_ms started over
    {"k": "param", "wall_s", "t_ms", "boot", "id", "value"}                    each PARAM_VALUE of
                                                                              ``--params`` / ``--set``
    {"k": "origin", "wall_s", "t_ms", "boot", "lat_e7", "lon_e7", "alt_mm"}     with ``--origin``:
    {"k": "home", "wall_s", "t_ms", "boot", "lat_e7", "lon_e7", "alt_mm", "xyz"} GPS_GLOBAL_ORIGIN
        (EKF2's origin: LOCAL_POSITION_NED is about it) and HOME_POSITION, asked for with
        REQUEST_MESSAGE at a boot's first heartbeats, written when they change

``--set NAME=VALUE`` sets a (float) parameter with PARAM_SET at each boot's first heartbeats,
before any ``--params`` read, e.g. ``--set COM_OF_LOSS_T=1.0``.

``t_ms`` is the newest time_boot_ms of PX4's LOCAL_POSITION_NED / ATTITUDE (autopilot time; other
messages' stamps can be stale), ``boot`` counts PX4 restarts seen.  Mode names are decoded here
(PX4's custom_mode: main << 16 | sub << 24), independently of the companion's code.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import struct
import time
from typing import IO, Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import development as mavlink  # noqa: E402 - after MAVLINK20

MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
        7: "STABILIZED", 8: "RATTITUDE"}
AUTO = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
        8: "FOLLOW_TARGET", 9: "PRECLAND"}
OBSERVER_SYSID, OBSERVER_COMPID = 254, 190
REBOOT_MS = 2000  # time_boot_ms falling back by more than this: PX4 started over
INT_PARAM_TYPES = (1, 2, 3, 4, 5, 6)  # MAV_PARAM_TYPE_UINT8 .. INT32
REQUEST_HEARTBEATS = 3  # stream requests go out with each of a boot's first heartbeats


def mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return f"AUTO.{AUTO.get(sub, sub)}"
    return MAIN.get(main, f"MODE({main},{sub})")


class Observer:
    def __init__(self, sock: socket.socket, out: IO[str], px4: tuple[str, int],
                 streams_us: dict[int, int], params: tuple[str, ...] = (),
                 sets: tuple[tuple[str, float], ...] = (), origin: bool = False) -> None:
        self.sock, self.out, self.px4 = sock, out, px4
        self.streams_us = streams_us
        self.sets = sets
        self.params = tuple(dict.fromkeys(params + tuple(name for name, _ in sets)))
        self.mav = mavlink.MAVLink(None, srcSystem=OBSERVER_SYSID, srcComponent=OBSERVER_COMPID)
        self.mav.robust_parsing = True
        self.seq = 0
        self.t_ms: int | None = None
        self.boot = 0
        self.heartbeats_in_boot = 0
        self.last_mode: tuple[int, int] | None = None
        self.last_lpn_ms: int | None = None
        self.last_rates: tuple[float, float, float] | None = None
        self.origin = origin
        self.last_geo: dict[str, tuple[int, int, int]] = {}  # origin / home as last written

    def write(self, kind: str, **fields: Any) -> None:
        rec = {"k": kind, "wall_s": round(time.time(), 4), "t_ms": self.t_ms, "boot": self.boot}
        rec.update(fields)
        self.out.write(json.dumps(rec) + "\n")
        self.out.flush()

    def send(self, msg: Any) -> None:
        self.mav.seq = self.seq
        self.seq = (self.seq + 1) & 0xFF
        self.sock.sendto(bytes(msg.pack(self.mav)), self.px4)

    def request_streams(self) -> None:
        """SET_MESSAGE_INTERVAL for each stream and PARAM_REQUEST_READ for each parameter
        (idempotent: sent at a boot's first heartbeats)."""
        for msgid, interval_us in self.streams_us.items():
            self.send(mavlink.MAVLink_command_long_message(
                1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, interval_us, 0, 0, 0, 0, 0))
        if self.origin:
            for msgid in (mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAVLINK_MSG_ID_HOME_POSITION):
                self.send(mavlink.MAVLink_command_long_message(
                    1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msgid, 0, 0, 0, 0, 0, 0))
        for name, value in self.sets:
            self.send(mavlink.MAVLink_param_set_message(
                1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
        for name in self.params:
            self.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))

    def clock(self, t_ms: int) -> None:
        if self.t_ms is not None and t_ms < self.t_ms - REBOOT_MS:
            self.boot += 1
            before, self.t_ms = self.t_ms, t_ms
            self.heartbeats_in_boot = 0
            self.last_mode = None
            self.last_lpn_ms = None
            self.last_geo.clear()
            self.write("reboot", before_ms=before)
        elif self.t_ms is None or t_ms > self.t_ms:
            self.t_ms = t_ms

    def handle(self, m: Any) -> None:
        if m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
            return
        kind = m.get_type()
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE"):
            self.clock(int(m.time_boot_ms))
        if kind == "HEARTBEAT":
            self.write("hb", custom_mode=int(m.custom_mode), mode=mode_name(int(m.custom_mode)),
                       armed=bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
            self.heartbeats_in_boot += 1
            if self.heartbeats_in_boot <= REQUEST_HEARTBEATS:
                self.request_streams()
        elif kind == "CURRENT_MODE":
            key = (int(m.custom_mode), int(m.intended_custom_mode))
            if key != self.last_mode:
                self.last_mode = key
                self.write("mode", custom_mode=key[0], mode=mode_name(key[0]),
                           intended=mode_name(key[1]))
        elif kind == "LOCAL_POSITION_NED":
            t = int(m.time_boot_ms)
            if self.last_lpn_ms is None or t - self.last_lpn_ms >= 100:
                self.last_lpn_ms = t
                self.write("lpn", x=round(float(m.x), 3), y=round(float(m.y), 3),
                           z=round(float(m.z), 3), vz=round(float(m.vz), 3))
        elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION") and self.origin:
            geo = (int(m.latitude), int(m.longitude), int(m.altitude))
            name = "origin" if kind == "GPS_GLOBAL_ORIGIN" else "home"
            if self.last_geo.get(name) != geo:
                self.last_geo[name] = geo
                extra = {"xyz": [round(float(m.x), 3), round(float(m.y), 3), round(float(m.z), 3)]} \
                    if name == "home" else {}
                self.write(name, lat_e7=geo[0], lon_e7=geo[1], alt_mm=geo[2], **extra)
        elif kind == "HIL_STATE_QUATERNION":
            self.write("truth", time_usec=int(m.time_usec), lat_e7=int(m.lat), lon_e7=int(m.lon),
                       alt_mm=int(m.alt), v_cm_s=[int(m.vx), int(m.vy), int(m.vz)],
                       q=[round(float(x), 6) for x in m.attitude_quaternion])
        elif kind == "ATTITUDE_TARGET":
            rates = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
            if rates != self.last_rates:
                self.last_rates = rates
                self.write("rates_sp", rates=list(rates))
        elif kind == "STATUSTEXT":
            self.write("text", severity=int(m.severity), text=str(m.text))
        elif kind == "PARAM_VALUE" and str(m.param_id) in self.params:
            value: float | int = float(m.param_value)
            if int(m.param_type) in INT_PARAM_TYPES:  # PX4 sends integers bytewise
                value = struct.unpack("<i", struct.pack("<f", value))[0]
            self.write("param", id=str(m.param_id), value=value)
        elif kind == "COMMAND_ACK" and int(m.target_system) == OBSERVER_SYSID:
            self.write("ack", command=int(m.command), result=int(m.result))

    def run(self) -> None:
        while True:
            data, _ = self.sock.recvfrom(65535)
            try:
                msgs = self.mav.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for m in msgs:
                if m.get_type() not in ("BAD_DATA", "UNKNOWN"):
                    self.handle(m)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="JSON lines file (appended)")
    ap.add_argument("--port", type=int, default=14550, help="UDP port PX4 sends its GCS link to")
    ap.add_argument("--px4-port", type=int, default=18570, help="PX4's GCS link port (18570 + N)")
    ap.add_argument("--mode-hz", type=float, default=50.0,
                    help="CURRENT_MODE, LOCAL_POSITION_NED and ATTITUDE_TARGET rate asked for, Hz")
    ap.add_argument("--truth-hz", type=float, default=0.0,
                    help="HIL_STATE_QUATERNION (SIH ground truth) rate, Hz (0: not asked)")
    ap.add_argument("--params", default="", help="comma-separated PX4 parameters to read once per boot")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="set a float PX4 parameter at each boot (repeatable)")
    ap.add_argument("--origin", action="store_true",
                    help="ask for GPS_GLOBAL_ORIGIN and HOME_POSITION and record them")
    args = ap.parse_args(argv)
    fast_us = round(1e6 / args.mode_hz)
    streams = {mavlink.MAVLINK_MSG_ID_CURRENT_MODE: fast_us,
               mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: fast_us,
               mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: fast_us}
    if args.truth_hz > 0:
        streams[mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION] = round(1e6 / args.truth_hz)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("0.0.0.0", args.port))
    with open(args.out, "a", encoding="utf-8") as out:
        params = tuple(p for p in args.params.split(",") if p)
        sets = tuple((k, float(v)) for k, v in (item.split("=", 1) for item in args.set))
        Observer(sock, out, ("127.0.0.1", args.px4_port), streams, params, sets,
                 origin=args.origin).run()


if __name__ == "__main__":
    main()
