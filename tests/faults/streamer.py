"""A separate client process for the process-fault tests: arm, OFFBOARD, climb, keep streaming.

``python -m tests.faults.streamer --mock-port P --listen-port L [--altitude-m 2] [--rate-hz 20]
[--signing-key FILE] [--loss-action N]``.  It streams SET_POSITION_TARGET_LOCAL_NED (hold
``altitude-m`` above home) at ``rate-hz``, arms, enters OFFBOARD, prints ``streamer climbed
time_boot_ms=...`` once above 75 % of the altitude, and streams until it is killed (the test
SIGKILLs it).  With ``--loss-action`` it first sets COM_OBL_RC_ACT over the parameter protocol.
"""

from __future__ import annotations

import argparse
import stat
import struct
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from .mavclient import MAIN_OFFBOARD, Client


def position_setpoint(z_m: float) -> object:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, 0.0, 0.0, z_m,
        0, 0, 0, 0, 0, 0, 0.0, 0)


def _key(path: str | None) -> bytes | None:
    if not path:
        return None
    p = Path(path)
    if p.stat().st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SystemExit("streamer: key file readable by others")
    text = p.read_bytes().strip()
    return bytes.fromhex(text.decode()) if len(text) == 64 else p.read_bytes()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="streamer")
    ap.add_argument("--mock-port", type=int, required=True)
    ap.add_argument("--listen-port", type=int, required=True)
    ap.add_argument("--altitude-m", type=float, default=2.0)
    ap.add_argument("--rate-hz", type=float, default=20.0)
    ap.add_argument("--signing-key")
    ap.add_argument("--loss-action", type=int, help="COM_OBL_RC_ACT to set first")
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args(argv)
    z_sp = -args.altitude_m
    period = 1.0 / args.rate_hz
    c = Client(("127.0.0.1", args.mock_port), args.listen_port, key=_key(args.signing_key))

    def stream() -> None:
        c.send(position_setpoint(z_sp))

    if args.loss_action is not None:
        # INT32 parameter, encoded bytewise in the float field as PX4 expects.
        wire = struct.unpack("<f", struct.pack("<i", args.loss_action))[0]
        c.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", wire,
                                                 mavlink.MAV_PARAM_TYPE_INT32))
        pv = c.wait_for(lambda m: m.get_type() == "PARAM_VALUE"
                        and m.param_id == "COM_OBL_RC_ACT", 3.0)
        if pv is None or struct.unpack("<i", struct.pack("<f", pv.param_value))[0] != \
                args.loss_action:
            print("streamer: COM_OBL_RC_ACT not set", flush=True)
            return 1
    c.wait_for(lambda m: False, 0.3, each=stream, period_s=period)
    if c.command(400, 1, 0, each=stream) != 0:
        print("streamer: arming refused", flush=True)
        return 1
    if c.command(176, 1, MAIN_OFFBOARD, 0, each=stream) != 0:
        print("streamer: OFFBOARD refused", flush=True)
        return 1
    up = c.wait_for(lambda m: m.get_type() == "LOCAL_POSITION_NED"
                    and m.z < 0.75 * z_sp, args.timeout, each=stream, period_s=period)
    if up is None:
        print("streamer: did not climb", flush=True)
        return 1
    print(f"streamer climbed time_boot_ms={up.time_boot_ms}", flush=True)
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline:  # until SIGKILL
        c.wait_for(lambda m: False, period, each=stream, period_s=period)
    return 0


if __name__ == "__main__":
    sys.exit(main())
