"""Sans-I/O framing of a MAVLink byte stream (serial, TCP) into packets for the codec.

Why: over UDP every datagram holds whole frames, and :meth:`MavlinkCodec.decode` takes one
datagram at a time.  A serial port or a TCP socket delivers bytes in arbitrary pieces: a frame
may arrive in three reads, two frames in one, and a serial line adds noise between frames (line
glitches, a boot banner, a baud-rate mismatch).  :class:`StreamFramer` keeps the bytes of a frame
that is not complete yet and hands out *packets* the codec decodes exactly as datagrams:

* one packet per valid frame (magic, length, known message id, CRC with its CRC_EXTRA), and
* one packet per run of bytes between valid frames, so the codec classifies and counts it as it
  does for a bad datagram (``garbage``, ``bad_crc``, ``truncated``, ``unknown_msgid``...).

Resynchronisation: a magic byte (0xFD / 0xFE) inside garbage looks like the start of a frame;
its length byte then says how many bytes to wait for (at most :data:`MAX_FRAME_BYTES`).  Once
they are there its CRC decides: a false start costs one byte (scanning goes on at the next byte),
never the real frame that may begin inside it.  The cost is latency: a real frame that follows a
false start by less than a frame's length is handed out only when the false candidate is complete
(at most 280 bytes later: 3 ms at 921600 baud, 49 ms at 57600).

Nothing here reads a clock or a device; tests feed literal bytes in every split.
"""

from __future__ import annotations

from companion.link.codec import (
    CRC_LEN,
    HEADER_LEN_V1,
    HEADER_LEN_V2,
    IFLAG_SIGNED,
    MAGIC_V1,
    MAGIC_V2,
    SIGNATURE_LEN,
    frame_crc_ok,
)

MAX_FRAME_BYTES = HEADER_LEN_V2 + 255 + CRC_LEN + SIGNATURE_LEN  # longest MAVLink 2 frame, bytes


class StreamFramer:
    """Cuts a byte stream into frame and garbage packets; keeps at most one partial frame.

    Counters (cumulative): ``bytes_in``, ``frames`` (valid frames handed out), ``garbage_bytes``
    (bytes handed out in garbage packets) and ``garbage_runs`` (such packets).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.bytes_in = 0
        self.frames = 0
        self.garbage_bytes = 0
        self.garbage_runs = 0

    @property
    def pending_bytes(self) -> int:
        """Bytes held back: the start of a frame that is not complete yet."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[bytes]:
        """Add ``data``; return the packets that are complete now, in stream order."""
        self.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[bytes] = []
        n = len(buf)
        start = 0  # first byte not handed out yet (the garbage run begins here)
        i = 0
        while i < n:
            i = _next_magic(buf, i)
            if i >= n:
                break
            length = _candidate(buf, i)
            if length == 0:  # a frame may start here but is not complete: wait for more
                break
            if length < 0:  # not a frame: scan on from the next byte
                i += 1
                continue
            self._garbage(buf, start, i, out)
            out.append(bytes(buf[i:i + length]))
            self.frames += 1
            i += length
            start = i
        keep = min(i, n)
        self._garbage(buf, start, keep, out)
        del buf[:keep]
        return out

    def flush(self) -> list[bytes]:
        """At the end of the stream: whatever is held back, as one last garbage packet."""
        out: list[bytes] = []
        self._garbage(self._buf, 0, len(self._buf), out)
        self._buf.clear()
        return out

    def _garbage(self, buf: bytearray, start: int, end: int, out: list[bytes]) -> None:
        if end > start:
            out.append(bytes(buf[start:end]))
            self.garbage_bytes += end - start
            self.garbage_runs += 1


def _next_magic(buf: bytearray, i: int) -> int:
    """Index of the next 0xFD or 0xFE at or after ``i`` (``len(buf)`` if none)."""
    n = len(buf)
    v2 = buf.find(MAGIC_V2, i)
    v1 = buf.find(MAGIC_V1, i)
    return min(v2 if v2 >= 0 else n, v1 if v1 >= 0 else n)


def _candidate(buf: bytearray, i: int) -> int:
    """Length of the valid frame at ``i``; 0 if it cannot be told yet (too few bytes); -1 if not
    a frame (bad flags, unknown message id, bad CRC)."""
    avail = len(buf) - i
    if buf[i] == MAGIC_V2:
        if avail < 3:
            return 0
        incompat = buf[i + 2]
        if incompat & ~IFLAG_SIGNED:
            return -1
        total = HEADER_LEN_V2 + buf[i + 1] + CRC_LEN + (SIGNATURE_LEN if incompat else 0)
        if avail < total:
            return 0
        msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        body_end = i + HEADER_LEN_V2 + buf[i + 1]
    else:
        if avail < 2:
            return 0
        total = HEADER_LEN_V1 + buf[i + 1] + CRC_LEN
        if avail < total:
            return 0
        msgid = buf[i + 5]
        body_end = i + HEADER_LEN_V1 + buf[i + 1]
    return total if frame_crc_ok(bytes(buf[i:body_end + CRC_LEN]), msgid) else -1
