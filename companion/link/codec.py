"""Sans-I/O MAVLink 2 codec around pymavlink's generated ``development`` dialect.

Why ``development``: it is the dialect PX4 is built with (``MAVLINK_DIALECT "development"`` in
PX4's mavlink module: ``common`` plus the messages still being standardised), so PX4's
CURRENT_MODE (436) and AVAILABLE_MODES (435), which ``common`` lacks, decode instead of being
dropped as ``unknown_msgid``.  Every ``common`` message is in it unchanged (same ids, fields and
CRC_EXTRA), so nothing else changes on the wire.

Why a wrapper: pymavlink's generated ``MAVLink`` class encodes and decodes without any
file or socket, but (a) only ``send()`` advances ``seq``, so a sans-I/O user must own
the sequence number; (b) ``parse_buffer`` raises on bad input and resynchronises
silently, so nobody can say *what* was wrong with a datagram. This module scans each
datagram for frames itself, classifies every defect by kind, and hands only
well-formed, CRC-checked, finite frames to pymavlink's decoder.

A UDP datagram is self-contained: a frame cut at the end of a datagram is counted as
``truncated``; nothing is carried over to the next datagram.  A byte stream (serial, TCP) is cut
into such packets first by :class:`companion.link.framing.StreamFramer`, which holds a partial
frame back until it is complete.

MAVLink 2 signing: ``enable_signing`` installs the key into pymavlink's own signing
state, so outgoing frames are signed by ``msg.pack`` and incoming signatures (and
replayed timestamps) are checked by pymavlink's ``decode``; this codec only classifies
the outcome (``unsigned`` / ``bad_signature``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from pymavlink.dialects.v20 import development as dialect

__all__ = [
    "BAD_KINDS",
    "DEFAULT_FINITE_FIELDS",
    "DecodeResult",
    "DecodedFrame",
    "MavlinkCodec",
    "dialect",
    "frame_crc_ok",
    "signing_timestamp_10us",
]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_LEN_V2 = 10  # bytes, magic..msgid
HEADER_LEN_V1 = 6  # bytes
CRC_LEN = 2  # bytes
SIGNATURE_LEN = 13  # bytes: link_id (1) + timestamp (6) + signature (6)
IFLAG_SIGNED = 0x01

#: Every kind of bad input the codec can report, in a stable order.
BAD_KINDS: tuple[str, ...] = (
    "empty",  # a zero-length datagram
    "garbage",  # bytes that do not start any frame
    "truncated",  # a frame header or body cut by the end of the datagram
    "bad_header",  # unknown incompat_flags bits
    "bad_crc",  # checksum mismatch (with CRC_EXTRA of the message id)
    "mavlink1",  # a valid MAVLink 1 frame where MAVLink 2 is required
    "unknown_msgid",  # message id not in the dialect (cannot be CRC-checked)
    "oversized",  # datagram above max_datagram_bytes (dropped whole)
    "non_finite",  # NaN/inf in a field that must be finite
    "unsigned",  # unsigned frame while signing is required
    "bad_signature",  # wrong signature or replayed (old) timestamp
    "undecodable",  # pymavlink refused a frame that passed all checks above
)

#: Fields that must be finite for a frame to be accepted at all (MAVLink field names).
#: Other float fields may legitimately carry NaN ("unused", e.g. COMMAND_LONG params,
#: HOME_POSITION approach vector) and are left for the event layer to judge.
DEFAULT_FINITE_FIELDS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz"),
        "ATTITUDE_QUATERNION": ("q1", "q2", "q3", "q4", "rollspeed", "pitchspeed", "yawspeed"),
        "ATTITUDE": ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
        "FOLLOW_TARGET": ("alt",),
        "HOME_POSITION": ("x", "y", "z"),
        "SET_ATTITUDE_TARGET": (
            "q",
            "body_roll_rate",
            "body_pitch_rate",
            "body_yaw_rate",
            "thrust",
        ),
    }
)


@dataclass(frozen=True, slots=True)
class DecodedFrame:
    """One valid frame: header fields, the exact bytes received, and pymavlink's message."""

    sysid: int
    compid: int
    msgid: int
    seq: int
    signed: bool
    frame: bytes  # raw frame bytes exactly as on the wire (for the tlog)
    msg: Any  # pymavlink MAVLink_message subclass (e.g. MAVLink_heartbeat_message)

    @property
    def name(self) -> str:
        """MAVLink message name, e.g. ``"HEARTBEAT"``."""
        return str(self.msg.get_type())


@dataclass(frozen=True, slots=True)
class DecodeResult:
    """What one datagram contained: the valid frames and the kinds of defects, in order."""

    frames: tuple[DecodedFrame, ...]
    errors: tuple[str, ...]

    @property
    def bad(self) -> bool:
        """True if the datagram held any defect (or nothing valid at all)."""
        return bool(self.errors) or not self.frames


SIGNING_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z, MAVLink signing epoch


def signing_timestamp_10us(unix_s: float) -> int:
    """MAVLink 2 signing timestamp (10 us units since 2015-01-01 UTC) for a UNIX time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


def _is_finite(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_is_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def _crc(frame_without_crc: bytes, crc_extra: int) -> int:
    acc = dialect.x25crc(frame_without_crc[1:])
    acc.accumulate(bytes((crc_extra,)))
    return int(acc.crc)


def frame_crc_ok(frame_to_crc: bytes, msgid: int) -> bool:
    """True if ``frame_to_crc`` (magic .. CRC, without signature) has the right checksum for
    ``msgid`` in this dialect; False for an unknown message id (it cannot be checked)."""
    cls = dialect.mavlink_map.get(msgid)
    if cls is None or len(frame_to_crc) < 3:
        return False
    crc_rx = frame_to_crc[-2] | (frame_to_crc[-1] << 8)
    return _crc(frame_to_crc[:-2], cls.crc_extra) == crc_rx


class MavlinkCodec:
    """MAVLink 2 encoder/decoder that owns ``seq`` and counts bad input by kind.

    Parameters
    ----------
    src_system, src_component : int
        Our system and component id, written into every encoded frame.
    max_datagram_bytes : int
        Datagrams larger than this are dropped whole as ``oversized`` (bytes).
    finite_fields : mapping of message name -> field names
        Frames with NaN/inf in these fields are dropped as ``non_finite``.
    """

    def __init__(
        self,
        src_system: int = 1,
        src_component: int = 191,
        *,
        max_datagram_bytes: int = 8192,
        finite_fields: Mapping[str, tuple[str, ...]] = DEFAULT_FINITE_FIELDS,
    ) -> None:
        if not (1 <= src_system <= 255 and 0 <= src_component <= 255):
            raise ValueError(f"bad MAVLink ids: system {src_system}, component {src_component}")
        self._mav = dialect.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self._seq = 0
        self._max_datagram_bytes = max_datagram_bytes
        self._finite_fields = finite_fields
        self._require_signed = False
        self._bad: dict[str, int] = {kind: 0 for kind in BAD_KINDS}
        self.datagrams_received = 0
        self.datagrams_bad = 0
        self.frames_received = 0
        self.frames_sent = 0
        self.bytes_sent = 0

    # ------------------------------------------------------------------ identity
    @property
    def src_system(self) -> int:
        return int(self._mav.srcSystem)

    @src_system.setter
    def src_system(self, value: int) -> None:
        if not 1 <= value <= 255:
            raise ValueError(f"bad MAVLink system id {value}")
        self._mav.srcSystem = value

    @property
    def src_component(self) -> int:
        return int(self._mav.srcComponent)

    @property
    def seq(self) -> int:
        """Sequence number the next encoded frame will carry (0..255)."""
        return self._seq

    @property
    def bad_counts(self) -> dict[str, int]:
        """Snapshot of bad-input counters by kind (a copy; safe to keep)."""
        return dict(self._bad)

    # ------------------------------------------------------------------ signing
    def enable_signing(
        self,
        secret_key: bytes,
        *,
        link_id: int = 0,
        timestamp_10us: int,
        require_signed: bool = True,
    ) -> None:
        """Sign outgoing frames and check incoming signatures (MAVLink 2 signing).

        ``timestamp_10us`` is the signing clock (10 us units since 2015-01-01 UTC); the
        driver supplies it since this codec reads no clock. With ``require_signed``
        unsigned incoming frames are dropped and counted as ``unsigned``.
        """
        if len(secret_key) != 32:
            raise ValueError("MAVLink signing key must be 32 bytes")
        signing = self._mav.signing
        signing.secret_key = bytes(secret_key)
        signing.link_id = link_id
        signing.timestamp = max(int(signing.timestamp), int(timestamp_10us))
        signing.sign_outgoing = True
        self._require_signed = require_signed
        signing.allow_unsigned_callback = lambda _mav, _msgid: not self._require_signed

    def advance_signing_clock(self, timestamp_10us: int) -> None:
        """Move the signing timestamp forward (never back) from the driver's clock."""
        self._mav.signing.timestamp = max(int(self._mav.signing.timestamp), int(timestamp_10us))

    # ------------------------------------------------------------------ encode
    def encode(self, msg: Any) -> bytes:
        """Return exactly the MAVLink 2 frame for ``msg`` (trailing zeros truncated).

        Advances our sequence number; pymavlink's own ``seq`` is overwritten before
        each pack so it never matters.
        """
        self._mav.seq = self._seq
        frame = bytes(msg.pack(self._mav))
        self._seq = (self._seq + 1) & 0xFF
        self.frames_sent += 1
        self.bytes_sent += len(frame)
        return frame

    # ------------------------------------------------------------------ decode
    def decode(self, data: bytes) -> DecodeResult:
        """Split one datagram into valid frames; never raises on bad input."""
        self.datagrams_received += 1
        if len(data) > self._max_datagram_bytes:
            return self._finish((), ["oversized"])
        if not data:
            return self._finish((), ["empty"])
        buf = bytes(data)
        n = len(buf)
        i = 0
        frames: list[DecodedFrame] = []
        errors: list[str] = []
        in_bad_run = False  # bytes skipped after a failure belong to that failure
        while i < n:
            magic = buf[i]
            outcome: DecodedFrame | str | None
            length: int
            if magic == MAGIC_V2:
                outcome, length = self._try_v2(buf, i)
            elif magic == MAGIC_V1:
                outcome, length = self._try_v1(buf, i)
            else:
                outcome, length = None, 0
            if isinstance(outcome, DecodedFrame):
                frames.append(outcome)
                i += length
                in_bad_run = False
            elif outcome is not None and length > 0:  # rejected, but framing was sound
                errors.append(outcome)
                i += length
                in_bad_run = False
            elif outcome is not None:  # failed candidate: resync at the next byte
                errors.append(outcome)
                i += 1
                in_bad_run = True
            else:
                if not in_bad_run:
                    errors.append("garbage")
                    in_bad_run = True
                i += 1
        return self._finish(tuple(frames), errors)

    def _finish(self, frames: tuple[DecodedFrame, ...], errors: list[str]) -> DecodeResult:
        for kind in errors:
            self._bad[kind] += 1
        self.frames_received += len(frames)
        result = DecodeResult(frames, tuple(errors))
        if result.bad:
            self.datagrams_bad += 1
        return result

    def _try_v1(self, buf: bytes, i: int) -> tuple[str | None, int]:
        """A MAVLink 1 frame is only recognised if its CRC checks; else it is garbage."""
        if len(buf) - i < HEADER_LEN_V1 + CRC_LEN:
            return None, 0
        mlen = buf[i + 1]
        total = HEADER_LEN_V1 + mlen + CRC_LEN
        if len(buf) - i < total:
            return None, 0
        cls = dialect.mavlink_map.get(buf[i + 5])
        if cls is None:
            return None, 0
        body_end = i + HEADER_LEN_V1 + mlen
        crc_rx = buf[body_end] | (buf[body_end + 1] << 8)
        if _crc(buf[i:body_end], cls.crc_extra) != crc_rx:
            return None, 0
        return "mavlink1", total

    def _try_v2(self, buf: bytes, i: int) -> tuple[DecodedFrame | str, int]:
        if len(buf) - i < HEADER_LEN_V2 + CRC_LEN:
            return "truncated", 0
        mlen = buf[i + 1]
        incompat = buf[i + 2]
        if incompat & ~IFLAG_SIGNED:
            return "bad_header", 0
        signed = bool(incompat & IFLAG_SIGNED)
        body_end = i + HEADER_LEN_V2 + mlen
        total = HEADER_LEN_V2 + mlen + CRC_LEN + (SIGNATURE_LEN if signed else 0)
        if len(buf) - i < total:
            return "truncated", 0
        msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        cls = dialect.mavlink_map.get(msgid)
        if cls is None:
            return "unknown_msgid", total
        crc_rx = buf[body_end] | (buf[body_end + 1] << 8)
        if _crc(buf[i:body_end], cls.crc_extra) != crc_rx:
            return "bad_crc", 0
        # A payload longer than this dialect knows is legal MAVLink 2: a newer sender's
        # extension fields, which receivers ignore (pymavlink truncates them).
        if self._require_signed and not signed:
            return "unsigned", total
        frame = buf[i : i + total]
        try:
            msg = self._mav.decode(bytearray(frame))
        except dialect.MAVError as exc:
            kind = "bad_signature" if "signature" in str(exc).lower() else "undecodable"
            return kind, total
        except Exception:  # noqa: BLE001 - pymavlink bug on odd payloads: count, never raise
            return "undecodable", total
        if signed and self._mav.signing.secret_key is not None and not msg.get_signed():
            return "bad_signature", total
        for field in self._finite_fields.get(msg.get_type(), ()):
            if not _is_finite(getattr(msg, field, 0.0)):
                return "non_finite", total
        decoded = DecodedFrame(
            sysid=buf[i + 5],
            compid=buf[i + 6],
            msgid=msgid,
            seq=buf[i + 4],
            signed=signed,
            frame=frame,
            msg=msg,
        )
        return decoded, total
