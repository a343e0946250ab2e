"""Sans-I/O MAVLink 2 codec: bytes in, messages out, and the reverse; no socket, no clock.

pymavlink's generated dialect does the field packing; this module owns what ``mavutil`` would hide:
the sequence number (only ``MAVLink.send`` advances it, and we never call ``send``), the framing of
a UDP datagram into frames, and the *classification* of everything that is not a good MAVLink 2
frame.  Bad input is counted by kind in :class:`Counters` and dropped; nothing here raises on input
bytes, whatever they are (the fuzz tests feed it random and mutated datagrams).

MAVLink 2 signing (``sitl_mock.signing``): an :class:`Encoder` with :meth:`Encoder.enable_signing`
signs every frame it packs; a :class:`Decoder` given a :class:`~sitl_mock.signing.Verifier`
*requires* signing: every frame (HEARTBEAT included: a client's heartbeat does nothing in the mock
but could make a link send to its sender) must be signed with the key and newer than the last one
of its stream, or it is dropped and counted as ``unsigned``, ``bad_signature`` or ``replayed``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.signing import Verifier

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN_V2 = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
HEADER_LEN_V1 = 6
CRC_LEN = 2
SIGNATURE_LEN = 13


@dataclass(slots=True)
class Counters:
    """Frames seen on one link, by kind (mutable tally, read by the status line and the log)."""

    ok: int = 0  # good MAVLink 2 frames decoded
    bad_crc: int = 0
    mavlink1: int = 0  # well-framed MAVLink 1 (ignored: the mock speaks MAVLink 2 only)
    unknown_id: int = 0  # message id not in the dialect (CRC cannot be checked)
    truncated: int = 0  # header announces more bytes than the datagram holds
    garbage: int = 0  # datagrams (or tails) that hold bytes outside any frame
    undecodable: int = 0  # CRC right but the payload would not unpack
    invalid: int = 0  # decoded but rejected by the autopilot (NaN, out of range, bad target)
    unsigned: int = 0  # signing required, frame not signed
    bad_signature: int = 0  # signing required, signature not made with the key
    replayed: int = 0  # signing required, timestamp not newer than the stream's last

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def add(self, other: Counters) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


def _crc_x25(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX as MAVLink's x25crc (pymavlink's class is equivalent, but slower)."""
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


class Encoder:
    """Packs messages as one sender (system id, component id) on one link; owns ``seq``."""

    def __init__(self, system_id: int, component_id: int) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self.seq = 0

    def enable_signing(self, key: bytes, link_id: int, timestamp_10us: int) -> None:
        """Sign every frame from now on (MAVLink 2 signing, ``link_id`` 0..255).

        ``timestamp_10us`` is the signing clock (10 us units since 2015-01-01 UTC); the driver
        moves it with :meth:`advance_signing_clock`, pymavlink adds 1 per frame signed."""
        if len(key) != 32:
            raise ValueError("MAVLink signing key must be 32 bytes")
        signing = self._mav.signing
        signing.secret_key = bytes(key)
        signing.link_id = link_id & 0xFF
        signing.timestamp = max(int(signing.timestamp), int(timestamp_10us))
        signing.sign_outgoing = True

    def advance_signing_clock(self, timestamp_10us: int) -> None:
        """Move the signing timestamp forward (never back)."""
        signing = self._mav.signing
        signing.timestamp = max(int(signing.timestamp), int(timestamp_10us))

    @property
    def signing(self) -> bool:
        return bool(self._mav.signing.sign_outgoing)

    def encode(self, msg: Any) -> bytes:
        """MAVLink 2 frame of ``msg`` (signed if enabled); advances the sequence number."""
        self._mav.seq = self.seq
        frame = bytes(msg.pack(self._mav))
        self.seq = (self.seq + 1) & 0xFF
        return frame


class Decoder:
    """Splits datagrams into frames and decodes the good MAVLink 2 ones."""

    def __init__(self, verifier: Verifier | None = None) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=0, srcComponent=0)
        self._mav.robust_parsing = True
        self.counters = Counters()
        self.verifier = verifier  # set: signing required on this link
        self._refused = False  # the last frame had a good CRC but was refused by signing

    def decode_datagram(self, data: bytes) -> list[Any]:
        """All good MAVLink 2 messages of ``data`` in order; everything else is counted."""
        out: list[Any] = []
        i = 0
        n = len(data)
        garbage = False
        c = self.counters
        while i < n:
            magic = data[i]
            if magic == MAGIC_V2:
                if n - i < HEADER_LEN_V2 + CRC_LEN:
                    c.truncated += 1
                    break
                plen = data[i + 1]
                incompat = data[i + 2]
                sig = SIGNATURE_LEN if incompat & mavlink.MAVLINK_IFLAG_SIGNED else 0
                flen = HEADER_LEN_V2 + plen + CRC_LEN + sig
                if n - i < flen:
                    c.truncated += 1
                    break
                frame = data[i:i + flen]
                msg = self._decode_v2(frame, plen)
                if msg is not None:
                    out.append(msg)
                    i += flen
                elif self._refused:  # a good frame refused by signing: skip it whole
                    i += flen
                else:
                    i += 1  # resynchronise on the next magic byte after a bad frame
                    i = self._next_magic(data, i)
                continue
            if magic == MAGIC_V1 and n - i >= HEADER_LEN_V1 + CRC_LEN:
                flen = HEADER_LEN_V1 + data[i + 1] + CRC_LEN
                if n - i >= flen and self._crc_ok_v1(data[i:i + flen]):
                    c.mavlink1 += 1
                    i += flen
                    continue
            garbage = True
            i = self._next_magic(data, i + 1)
        if garbage:
            c.garbage += 1
        return out

    @staticmethod
    def _next_magic(data: bytes, start: int) -> int:
        i2 = data.find(MAGIC_V2, start)
        i1 = data.find(MAGIC_V1, start)
        candidates = [k for k in (i1, i2) if k >= 0]
        return min(candidates) if candidates else len(data)

    def _crc_ok_v1(self, frame: bytes) -> bool:
        msg_id = frame[5]
        cls = mavlink.mavlink_map.get(msg_id)
        if cls is None:
            return False
        crc = _crc_x25(bytes(frame[1:-2]) + bytes((cls.crc_extra,)))
        return crc == frame[-2] | (frame[-1] << 8)

    def _decode_v2(self, frame: bytes, plen: int) -> Any | None:
        c = self.counters
        self._refused = False
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        cls = mavlink.mavlink_map.get(msg_id)
        if cls is None:
            c.unknown_id += 1
            return None
        end = HEADER_LEN_V2 + plen
        crc = _crc_x25(bytes(frame[1:end]) + bytes((cls.crc_extra,)))
        if crc != (frame[end] | (frame[end + 1] << 8)):
            c.bad_crc += 1
            return None
        if self.verifier is not None:
            refused = self.verifier.check(frame)
            if refused is not None:
                setattr(c, refused, getattr(c, refused) + 1)
                self._refused = True
                return None
        try:
            msg = self._mav.decode(bytearray(frame))
        except Exception:  # noqa: BLE001 - any failure of the generated code is bad input
            c.undecodable += 1
            return None
        if msg is None or msg.get_type() in ("BAD_DATA", "UNKNOWN"):
            c.undecodable += 1
            return None
        c.ok += 1
        return msg
