"""Seeded generator of bad MAVLink datagrams, for flooding any UDP port (mock or companion).

Every datagram has one *kind* (:data:`KINDS`), so a test can say what it sent.  Randomness comes
only from the ``numpy.random.Generator`` passed in (same seed, same bytes).  Valid frames are
encoded by pymavlink's generated MAVLink 2 dialect from *seed messages*; mutations start from
them.

Kinds
-----
random        random bytes, 1..300 long
oversized     1..4 kB of random bytes with magic bytes sprinkled in, or a frame of a known message
              whose payload is 255 bytes (longer than the message) with a correct CRC
truncated     a valid frame cut short
bad_crc       a valid frame with its CRC changed
bitflip       a valid frame with 1..3 bits flipped (CRC-16 catches every such error)
mavlink1      a valid MAVLink 1 frame (the peers speak MAVLink 2 only)
unknown_id    a MAVLink 2 frame with a message id not in the dialect
absurd        a valid frame with NaN, inf or absurd values (positions of 1e9 m, zero-norm
              quaternions, time_boot_ms going backwards, NaN command parameters)
other_system  a valid frame from an unexpected system id, or addressed to another system
glued         2..4 of the above concatenated with random bytes between them

Seed sets: :func:`vehicle_seeds` (what an autopilot receives: setpoints, commands, parameters)
and :func:`companion_seeds` (what a companion receives: telemetry, target reports).  Neither
holds a *valid* state-changing request (no well-formed arm, mode change or takeoff command): a
flood must never fly the vehicle by luck; absurd and mutated variants of such requests are there.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

KINDS = ("random", "oversized", "truncated", "bad_crc", "bitflip", "mavlink1", "unknown_id",
         "absurd", "other_system", "glued")
NAN = math.nan
INF = math.inf
MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE


@dataclass(frozen=True, slots=True)
class Datagram:
    kind: str
    data: bytes


def crc_x25(data: bytes, crc: int = 0xFFFF) -> int:
    """MAVLink's CRC-16/MCRF4XX (written here so the generator depends on no project code)."""
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def raw_frame_v2(msg_id: int, payload: bytes, crc_extra: int, sysid: int = 255,
                 compid: int = 190, seq: int = 0, incompat: int = 0) -> bytes:
    """A MAVLink 2 frame with any payload (up to 255 bytes) and a correct CRC."""
    header = bytes([MAGIC_V2, len(payload), incompat, 0, seq & 0xFF, sysid, compid]) + \
        msg_id.to_bytes(3, "little")
    crc = crc_x25(header[1:] + payload + bytes([crc_extra]))
    return header + payload + crc.to_bytes(2, "little")


# ------------------------------------------------------------------ seed messages
def vehicle_seeds() -> list[Any]:
    """Valid, harmless messages an autopilot port receives (well-formed: the flood's baseline)."""
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                          mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3),
        mavlink.MAVLink_ping_message(1000, 1, 0, 0),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, 0, 0, -2,
            0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                             mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                             NAN, NAN, NAN, NAN, NAN, NAN),
        mavlink.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1),
        mavlink.MAVLink_system_time_message(1_700_000_000_000_000, 1000),
    ]


def companion_seeds() -> list[Any]:
    """Valid telemetry and target reports a companion port receives."""
    px4_hold = (3 << 24) | (4 << 16)
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                          mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_hold,
                                          3, 3),
        mavlink.MAVLink_attitude_message(1000, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_attitude_quaternion_message(1000, 1, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_local_position_ned_message(1000, 0, 0, -1, 0, 0, 0),
        mavlink.MAVLink_global_position_int_message(1000, 473977420, 85455940, 489000, 1000,
                                                    0, 0, 0, 0),
        mavlink.MAVLink_follow_target_message(1000, 1, 473977420, 85455940, 490.0,
                                              [0, 0, 0], [0, 0, 0], [1, 0, 0, 0],
                                              [0, 0, 0], [0, 0, 0], 0),
        mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190),
    ]


def absurd_messages(rng: np.random.Generator) -> list[Any]:
    """Well-formed messages with values no sane sender produces (drawn anew on every call)."""
    big = float(rng.choice([1e9, -1e9, 3.4e38, -3.4e38]))
    bad = float(rng.choice([NAN, INF, -INF]))
    t_back = int(rng.integers(0, 1000))  # time_boot_ms far behind
    return [
        # setpoints
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], bad, 0, 0, 0.5),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, bad),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, [0, 0, 0, 0], 0, 0, 0, 0.5),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, [bad, 0, 0, 0], 0, 0, 0, 0.5),
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 64, [1, 0, 0, 0], 0, 0, 0, 0.0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, bad, 0, -2,
            0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, big, big, big,
            0, 0, 0, 0, 0, 0, bad, 0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_BODY_NED, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        # commands with NaN or absurd parameters
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                             bad, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                             big, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                             bad, 6, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                             1, big, bad, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                             32, bad, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_int_message(1, 1, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0,
                                            bad, bad, 0, 0, 2**31 - 1, -(2**31), bad),
        mavlink.MAVLink_command_long_message(1, 1, 65000, 0, bad, bad, bad, bad, bad, bad, bad),
        mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", bad, 9),
        mavlink.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9),
        # telemetry with absurd values (what a companion port would get)
        mavlink.MAVLink_local_position_ned_message(t_back, big, big, big, bad, 0, 0),
        mavlink.MAVLink_attitude_quaternion_message(t_back, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_attitude_message(t_back, bad, 0, 0, 0, 0, 0),
        mavlink.MAVLink_follow_target_message(t_back, 1, 2**31 - 1, -(2**31), bad,
                                              [0, 0, 0], [0, 0, 0], [0, 0, 0, 0],
                                              [0, 0, 0], [0, 0, 0], 0),
        mavlink.MAVLink_system_time_message(0, t_back),
    ]


def other_system_messages() -> list[Any]:
    """Valid requests addressed to some other system (the sender id is chosen at encoding)."""
    return [
        mavlink.MAVLink_command_long_message(7, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                             1, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_set_attitude_target_message(0, 9, 1, 128, [1, 0, 0, 0], 0, 0, 0, 1.0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 42, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1101_1111_1000, 0, 0, -50,
            0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_command_long_message(1, 99, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                             1, 6, 0, 0, 0, 0, 0),
    ]


# ------------------------------------------------------------------ the generator
class Mutator:
    """Draws bad datagrams of the requested kinds from seed messages.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    seeds : sequence of pymavlink messages
        Valid messages to mutate (default :func:`vehicle_seeds`).
    sysid, compid : int
        The expected sender (other_system frames use any other id).
    """

    def __init__(self, rng: np.random.Generator, seeds: Sequence[Any] | None = None,
                 sysid: int = 255, compid: int = 190) -> None:
        self.rng = rng
        self.seeds = list(seeds) if seeds is not None else vehicle_seeds()
        self.sysid = sysid
        self.compid = compid
        self._mavs: dict[tuple[int, int], mavlink.MAVLink] = {}
        self._seq = 0
        self._valid = [self.encode(m) for m in self.seeds]
        self._v1_seeds = [m for m in self.seeds if m.id < 256]
        self._known_ids = sorted({m.id for m in self.seeds})

    # -- encoding
    def encode(self, msg: Any, sysid: int | None = None, compid: int | None = None,
               mavlink1: bool = False) -> bytes:
        key = (self.sysid if sysid is None else sysid, self.compid if compid is None else compid)
        mav = self._mavs.get(key)
        if mav is None:
            mav = self._mavs[key] = mavlink.MAVLink(None, srcSystem=key[0], srcComponent=key[1])
        mav.seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        return bytes(msg.pack(mav, force_mavlink1=mavlink1))

    def _valid_frame(self) -> bytes:
        return self._valid[int(self.rng.integers(len(self._valid)))]

    def _any_valid_frame(self) -> bytes:
        """A valid frame of a seed (re-encoded: new seq) or an absurd message."""
        if self.rng.random() < 0.5:
            return self._valid_frame()
        return self._absurd()

    # -- one kind each
    def _random(self) -> bytes:
        return self.rng.bytes(int(self.rng.integers(1, 301)))

    def _oversized(self) -> bytes:
        if self.rng.random() < 0.5:
            blob = bytearray(self.rng.bytes(int(self.rng.integers(1000, 4001))))
            for _ in range(int(self.rng.integers(1, 20))):
                blob[int(self.rng.integers(len(blob)))] = MAGIC_V2
            return bytes(blob)
        msg_id = self._known_ids[int(self.rng.integers(len(self._known_ids)))]
        cls = mavlink.mavlink_map[msg_id]
        payload = bytearray(self.rng.bytes(255))
        return raw_frame_v2(msg_id, bytes(payload), cls.crc_extra, self.sysid, self.compid,
                            int(self.rng.integers(256)))

    def _truncated(self) -> bytes:
        f = self._valid_frame()
        return f[: int(self.rng.integers(1, len(f)))]

    def _bad_crc(self) -> bytes:
        f = bytearray(self._valid_frame())
        f[-1 - int(self.rng.integers(2))] ^= int(self.rng.integers(1, 256))
        return bytes(f)

    def _bitflip(self) -> bytes:
        f = bytearray(self._valid_frame())
        positions = self.rng.choice(len(f) * 8, size=int(self.rng.integers(1, 4)), replace=False)
        for bit in positions:
            f[int(bit) // 8] ^= 1 << (int(bit) % 8)
        return bytes(f)

    def _mavlink1(self) -> bytes:
        pool = self._v1_seeds or [mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)]
        return self.encode(pool[int(self.rng.integers(len(pool)))], mavlink1=True)

    def _unknown_id(self) -> bytes:
        while True:
            msg_id = int(self.rng.integers(0, 2**24))
            if msg_id not in mavlink.mavlink_map:
                break
        payload = self.rng.bytes(int(self.rng.integers(0, 256)))
        return raw_frame_v2(msg_id, payload, int(self.rng.integers(256)), self.sysid,
                            self.compid, int(self.rng.integers(256)))

    def _absurd(self) -> bytes:
        pool = absurd_messages(self.rng)
        return self.encode(pool[int(self.rng.integers(len(pool)))])

    def _other_system(self) -> bytes:
        sysid = int(self.rng.integers(1, 255))
        if sysid == self.sysid:
            sysid = (sysid % 253) + 2
        if self.rng.random() < 0.5:
            pool = other_system_messages()
            return self.encode(pool[int(self.rng.integers(len(pool)))])
        pool = self.seeds + absurd_messages(self.rng)
        return self.encode(pool[int(self.rng.integers(len(pool)))], sysid=sysid,
                           compid=int(self.rng.integers(256)))

    def _glued(self) -> bytes:
        parts: list[bytes] = []
        for _ in range(int(self.rng.integers(2, 5))):
            kind = KINDS[int(self.rng.integers(len(KINDS) - 1))]  # anything but glued
            parts.append(self.make(kind) if kind != "oversized" else self._truncated())
            parts.append(self.rng.bytes(int(self.rng.integers(0, 8))))
        return b"".join(parts)

    def make(self, kind: str) -> bytes:
        """One datagram of ``kind``."""
        return getattr(self, "_" + kind)()

    def datagrams(self, n: int, kinds: Sequence[str] = KINDS) -> Iterator[Datagram]:
        """``n`` datagrams, kinds cycled in order (so every kind gets n / len(kinds))."""
        for i in range(n):
            kind = kinds[i % len(kinds)]
            yield Datagram(kind, self.make(kind))


def flood(rng: np.random.Generator, n: int, seeds: Sequence[Any] | None = None,
          kinds: Sequence[str] = KINDS) -> list[Datagram]:
    """``n`` bad datagrams from a fresh :class:`Mutator` (convenience for tests and benchmarks)."""
    return list(Mutator(rng, seeds).datagrams(n, kinds))
