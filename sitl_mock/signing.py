"""MAVLink 2 message signing for the mock: the key file, and a sans-I/O signature checker.

The mock imports nothing from ``companion`` (the plant must not share the controller's bugs), so
this is its own small implementation of the MAVLink 2 signing specification
(https://mavlink.io/en/guide/message_signing.html):

* the 13-byte signature block after the CRC is ``link_id`` (1 byte), ``timestamp`` (6 bytes,
  little endian, units of 10 us since 2015-01-01 00:00:00 UTC) and the first 6 bytes of
  ``SHA-256(secret_key + header + payload + CRC + link_id + timestamp)``;
* a frame is *replayed* when its timestamp is not newer than the last one accepted from the same
  ``(link_id, system id, component id)`` stream, or when it opens a new stream with a timestamp
  more than one minute behind the local clock.

:class:`Verifier` checks the signature *before* it records the timestamp, so a forged frame with
a timestamp in the far future cannot lock an honest sender out (pymavlink's ``check_signature``
records the timestamp first).  It reads no clock: the driver moves :attr:`Verifier.now_10us`.

Outgoing frames are signed by pymavlink's generated dialect inside
:class:`sitl_mock.codec.Encoder` (``MAVLink.signing``), with the timestamp the driver gives.

The key is never put in an exception message, a log line or a ``repr``.
"""

from __future__ import annotations

import hashlib
import hmac
import stat
from pathlib import Path

KEY_LEN = 32  # bytes of a MAVLink 2 secret key
SIGNATURE_LEN = 13  # link_id (1) + timestamp (6) + signature (6), bytes
IFLAG_SIGNED = 0x01  # incompat_flags bit of a signed frame
EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z, the signing epoch, s since 1970
NEW_STREAM_WINDOW_10US = 6_000_000  # a new stream may be at most one minute behind, 10 us units

# Outcomes of Verifier.check (also the names of the codec's counters).
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
REPLAYED = "replayed"


class SigningKeyError(ValueError):
    """The key file is missing, unreadable, malformed or readable by others (one line)."""


def timestamp_10us(unix_s: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01 UTC) of a UNIX time in seconds."""
    return max(0, int((unix_s - EPOCH_UNIX_S) * 100_000))


def key_from_bytes(content: bytes) -> bytes:
    """The 32 key bytes of a key file's contents.

    Accepted: exactly 32 raw bytes; 64 hexadecimal characters (surrounding whitespace and a final
    newline allowed); any other non-empty text is a passphrase, hashed with SHA-256 as MAVProxy's
    ``signing setup PASSPHRASE`` does (and as the companion reads the same file).
    """
    if len(content) == KEY_LEN:
        return bytes(content)
    text = content.strip()
    if not text:
        raise SigningKeyError("signing key file is empty")
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()


def load_key(path: str | Path) -> bytes:
    """Read the key at ``path``; refuse a file that group or others may access (like ssh)."""
    p = Path(path)
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            raise SigningKeyError(f"signing key {p} is not a regular file")
        if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SigningKeyError(
                f"signing key {p} is accessible by group or others "
                f"(mode {stat.S_IMODE(info.st_mode):o}); run: chmod 600 {p}")
        content = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key {p}: {exc.strerror or exc}") from None
    return key_from_bytes(content)


def signature(key: bytes, signed_part: bytes) -> bytes:
    """First 6 bytes of SHA-256(key + frame up to and including link_id and timestamp)."""
    return hashlib.sha256(key + signed_part).digest()[:6]


class Verifier:
    """Checks signed MAVLink 2 frames of one link and remembers each stream's last timestamp.

    Parameters
    ----------
    key : bytes, shape (32,)
        The shared secret.
    now_10us : int
        The local signing clock (10 us since 2015-01-01); the driver moves it with
        :meth:`advance_clock`, and every accepted frame moves it to at least its timestamp.
    """

    __slots__ = ("_key", "_streams", "now_10us")

    def __init__(self, key: bytes, now_10us: int = 0) -> None:
        if len(key) != KEY_LEN:
            raise ValueError("MAVLink signing key must be 32 bytes")
        self._key = bytes(key)
        self.now_10us = int(now_10us)
        self._streams: dict[tuple[int, int, int], int] = {}

    def __repr__(self) -> str:  # never show the key
        return f"Verifier(streams={len(self._streams)}, now_10us={self.now_10us})"

    def advance_clock(self, now_10us: int) -> None:
        """Move the local clock forward (never back)."""
        self.now_10us = max(self.now_10us, int(now_10us))

    def check(self, frame: bytes) -> str | None:
        """None if ``frame`` (one whole MAVLink 2 frame, CRC already good) is signed, authentic
        and fresh; else :data:`UNSIGNED`, :data:`BAD_SIGNATURE` or :data:`REPLAYED`."""
        if len(frame) < SIGNATURE_LEN + 12 or not frame[2] & IFLAG_SIGNED:
            return UNSIGNED
        expected = signature(self._key, bytes(frame[:-6]))
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            return BAD_SIGNATURE
        link_id = frame[-SIGNATURE_LEN]
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return REPLAYED
        elif ts + NEW_STREAM_WINDOW_10US < self.now_10us:
            return REPLAYED
        self._streams[stream] = ts
        self.now_10us = max(self.now_10us, ts)
        return None
