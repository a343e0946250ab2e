"""A small blocking MAVLink 2 client for the fault tests: one UDP socket on 127.0.0.1, optional
signing, pymavlink's generated dialect as the codec (not ``mavutil``: no hidden global state).

The client owns its sequence number (``MAVLink.pack`` does not advance it) and, when signing, the
signing clock starts at the wall clock as ``mavutil.setup_signing`` does.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from typing import Any, Self

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

EPOCH_UNIX_S = 1_420_070_400  # MAVLink signing epoch, 2015-01-01 UTC
MAIN_OFFBOARD = 6
MAIN_AUTO, SUB_LOITER, SUB_LAND = 4, 3, 6
NAN = float("nan")


def signing_now_10us() -> int:
    return int((time.time() - EPOCH_UNIX_S) * 100_000)


def custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class Client:
    """MAVLink 2 over UDP from ``bind_port`` (0: any) to ``dest``; system ``sysid``/``compid``."""

    def __init__(self, dest: tuple[str, int], bind_port: int = 0, key: bytes | None = None,
                 sysid: int = 255, compid: int = 190, link_id: int = 0) -> None:
        self.dest = dest
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind_port))
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if key is not None:
            s = self.mav.signing
            s.secret_key = key
            s.link_id = link_id
            s.timestamp = signing_now_10us()
            s.sign_outgoing = True
            s.allow_unsigned_callback = lambda _mav, _msgid: False
        self.seq = 0
        self.sent = 0
        self.received = 0  # good messages
        self.bad = 0  # frames pymavlink refused (bad signature, unsigned, bad CRC)
        self.inbox: list[Any] = []

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def pack(self, msg: Any) -> bytes:
        """The frame of ``msg`` (signed if a key is set), not sent; advances seq."""
        self.mav.seq = self.seq
        frame = bytes(msg.pack(self.mav))
        self.seq = (self.seq + 1) & 0xFF
        return frame

    def send(self, msg: Any) -> bytes:
        frame = self.pack(msg)
        self.sock.sendto(frame, self.dest)
        self.sent += 1
        return frame

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        """Wait up to ``timeout_s`` for a datagram, then drain the socket; the good messages."""
        out: list[Any] = []
        self.sock.settimeout(timeout_s if timeout_s > 0 else None)
        if timeout_s <= 0:
            self.sock.setblocking(False)
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, TimeoutError):
                break
            self.sock.setblocking(False)
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() in ("BAD_DATA", "UNKNOWN"):
                    self.bad += 1
                else:
                    self.received += 1
                    out.append(m)
        self.inbox.extend(out)
        del self.inbox[:-2000]
        return out

    def wait_for(self, pred: Callable[[Any], bool], timeout_s: float = 5.0,
                 each: Callable[[], None] | None = None, period_s: float = 0.05) -> Any | None:
        """First message with ``pred(msg)``; ``each()`` is called every ``period_s`` meanwhile."""
        now = time.monotonic()
        deadline = now + timeout_s
        next_each = now
        while now < deadline:
            if each is not None and now >= next_each:
                each()
                next_each = now + period_s
            wake = min(deadline, next_each) if each is not None else deadline
            for m in self.poll(max(wake - now, 1e-4)):
                if pred(m):
                    return m
            now = time.monotonic()
        return None

    def command(self, command: int, *params: float, timeout_s: float = 3.0,
                each: Callable[[], None] | None = None) -> int | None:
        """COMMAND_LONG to 1/1; the COMMAND_ACK result (None: no answer)."""
        p = list(params) + [NAN] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
        ack = self.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                            timeout_s, each)
        return None if ack is None else int(ack.result)

    def ping(self, timeout_s: float = 2.0) -> bool:
        """A PING round trip: when it returns True, the mock has handled all we sent before."""
        self.seq_ping = getattr(self, "seq_ping", 0) + 1
        token = self.seq_ping
        self.send(mavlink.MAVLink_ping_message(int(time.time() * 1e6), token, 0, 0))
        return self.wait_for(lambda m: m.get_type() == "PING" and m.seq == token
                             and m.target_system == self.mav.srcSystem, timeout_s) is not None


def rates_setpoint(thrust: float, p: float = 0.0, q: float = 0.0, r: float = 0.0) -> Any:
    """SET_ATTITUDE_TARGET body rates (type_mask 128) and normalized thrust, to 1/1."""
    return mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1.0, 0.0, 0.0, 0.0],
                                                       p, q, r, thrust)


def arm_msg() -> Any:
    return mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                1, 0, 0, 0, 0, 0, 0)


def offboard_msg() -> Any:
    return mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1,
                                                MAIN_OFFBOARD, 0, 0, 0, 0, 0)
