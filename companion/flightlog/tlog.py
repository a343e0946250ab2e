"""Fast ``.tlog`` scanner: walks records by their headers, decodes almost nothing.

Why: a one-hour flight is a few million frames and pymavlink's full parse (unpack every
field of every frame) takes minutes; the link budget only needs, per frame, its time, its
length on the wire, its message id and its source ids. So:

* one tight Python loop finds where each record starts (8-byte big-endian UNIX microsecond
  stamp, then a MAVLink 2 frame ``0xFD`` with a 10-byte header, payload, 2-byte CRC and a
  13-byte signature when ``incompat_flags`` bit 0 is set, or a MAVLink 1 frame ``0xFE``
  with a 6-byte header and 2-byte CRC);
* numpy gathers the header fields of all records at once and checks every CRC (X.25 with
  the message's CRC_EXTRA) in one vectorised pass;
* a frame whose header or CRC is wrong starts a *defect*: the scanner resynchronises on the
  next record whose stamp is plausible and whose CRC checks, and reports the skipped bytes
  (offset, length) instead of raising. A record cut by the end of the file is reported as
  the truncated tail.

Nothing here opens a socket; :func:`scan_tlog` reads a file, :func:`scan_bytes` a buffer.
"""

from __future__ import annotations

import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import all as _dialect  # ardupilotmega + development (PX4) + the rest

STAMP_LEN = 8  # bytes, big-endian microseconds since the UNIX epoch
MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN_V2 = 10  # bytes
HEADER_LEN_V1 = 6  # bytes
CRC_LEN = 2  # bytes
SIGNATURE_LEN = 13  # bytes
MSGID_SET_ATTITUDE_TARGET = 82
_RESYNC_PAST_US = 60 * 1_000_000  # a resync candidate may be this much older than the last good stamp
_RESYNC_FUTURE_US = 24 * 3600 * 1_000_000  # ... or this much newer
_PLAUSIBLE_US = (946_684_800 * 1_000_000, 4_102_444_800 * 1_000_000)  # 2000 .. 2100, UNIX us
_MAX_RECORD_LEN = STAMP_LEN + HEADER_LEN_V2 + 255 + CRC_LEN + SIGNATURE_LEN  # bytes

_MAX_MSGID = max(_dialect.mavlink_map)
_CRC_EXTRA = np.full(_MAX_MSGID + 1, -1, dtype=np.int16)  # -1: unknown id, CRC not checkable
for _mid, _cls in _dialect.mavlink_map.items():
    _CRC_EXTRA[_mid] = _cls.crc_extra


def message_name(msgid: int) -> str:
    """MAVLink name of ``msgid`` (pymavlink's ``all`` dialect: common, ardupilotmega and PX4's
    development, e.g. CURRENT_MODE), or MSG_<id>."""
    cls = _dialect.mavlink_map.get(int(msgid))
    return str(cls.msgname) if cls is not None else f"MSG_{int(msgid)}"


@dataclass(frozen=True, slots=True)
class Defect:
    """Bytes of the tlog that are not a valid record: where, how many, and why."""

    offset: int  # byte offset in the file of the first bad byte
    length_bytes: int
    kind: str  # "bad_header", "bad_crc", "truncated_tail"


@dataclass(frozen=True, slots=True)
class TlogScan:
    """Every valid record of a tlog as parallel arrays of shape (n,), plus the defects.

    ``frame_offset`` points at the MAVLink magic byte (the stamp is the 8 bytes before it);
    ``frame_len_bytes`` is the frame as on the wire (header + payload + CRC [+ signature]).
    """

    data: bytes
    t_us: np.ndarray  # int64, UNIX microseconds
    frame_offset: np.ndarray  # int64
    frame_len_bytes: np.ndarray  # int64
    msgid: np.ndarray  # int64
    sysid: np.ndarray  # int64
    compid: np.ndarray  # int64
    signed: np.ndarray  # bool
    mavlink1: np.ndarray  # bool
    defects: tuple[Defect, ...] = field(default=())

    @property
    def n_frames(self) -> int:
        return int(self.t_us.shape[0])

    def frame(self, i: int) -> bytes:
        """The raw bytes of frame ``i``, as recorded."""
        start = int(self.frame_offset[i])
        return self.data[start : start + int(self.frame_len_bytes[i])]


def _walk(buf: bytes, start: int, end: int) -> tuple[list[int], int, str]:
    """Record offsets from ``start`` while headers look sound.

    Returns (offsets, stop_offset, why) with why in {"end", "bad_header", "truncated"}.
    This is the hot loop: keep it to byte indexing and integer arithmetic.
    """
    offsets: list[int] = []
    append = offsets.append
    i = start
    safe = end - _MAX_RECORD_LEN  # any record starting before this fits
    while i < safe:  # no bounds checks needed here
        magic = buf[i + 8]
        if magic == MAGIC_V2:
            flags = buf[i + 10]
            if flags > 1:
                return offsets, i, "bad_header"
            append(i)
            i += 20 + buf[i + 9] + (13 if flags else 0)
        elif magic == MAGIC_V1:
            append(i)
            i += 16 + buf[i + 9]
        else:
            return offsets, i, "bad_header"
    while i < end:
        if i + STAMP_LEN + 2 >= end:
            return offsets, i, "truncated"
        magic = buf[i + 8]
        if magic == MAGIC_V2:
            if i + 11 > end:
                return offsets, i, "truncated"
            flags = buf[i + 10]
            if flags > 1:
                return offsets, i, "bad_header"
            nxt = i + 20 + buf[i + 9] + (13 if flags else 0)
        elif magic == MAGIC_V1:
            nxt = i + 16 + buf[i + 9]
        else:
            return offsets, i, "bad_header"
        if nxt > end:
            return offsets, i, "truncated"
        append(i)
        i = nxt
    return offsets, i, "end"


_HEAD_LEN = STAMP_LEN + HEADER_LEN_V2  # bytes of a record read for its header fields


def _fields(arr: np.ndarray, rec_off: np.ndarray) -> dict[str, np.ndarray]:
    """Header fields of the records starting at ``rec_off`` (one vectorised gather)."""
    n = arr.shape[0]
    # all records but maybe a short MAVLink 1 one at the very end hold _HEAD_LEN bytes
    n_whole = int(np.searchsorted(rec_off, n - _HEAD_LEN, side="right")) if n >= _HEAD_LEN else 0
    windows = np.lib.stride_tricks.sliding_window_view(arr, _HEAD_LEN) if n_whole else None
    head = windows[rec_off] if n_whole == rec_off.size and windows is not None else None
    if head is None:
        head = np.zeros((rec_off.size, _HEAD_LEN), dtype=np.uint8)
        if windows is not None:
            head[:n_whole] = windows[rec_off[:n_whole]]
        for r in range(n_whole, rec_off.size):
            tail = arr[rec_off[r] : rec_off[r] + _HEAD_LEN]
            head[r, : tail.size] = tail
    stamp = np.ascontiguousarray(head[:, :STAMP_LEN]).view(">u8").ravel().astype(np.int64)

    def col(k: int) -> np.ndarray:
        """MAVLink header byte k of every record, as int64."""
        return head[:, STAMP_LEN + k].astype(np.int64)

    v2 = head[:, STAMP_LEN] == MAGIC_V2
    plen = col(1)
    signed = v2 & ((head[:, STAMP_LEN + 2] & 1) == 1)
    hdr = np.where(v2, HEADER_LEN_V2, HEADER_LEN_V1)
    return {
        "t_us": stamp,
        "frame_offset": rec_off + STAMP_LEN,
        "frame_len_bytes": hdr + plen + CRC_LEN + np.where(signed, SIGNATURE_LEN, 0),
        "msgid": np.where(v2, col(7) | (col(8) << 8) | (col(9) << 16), col(5)),
        "sysid": np.where(v2, col(5), col(3)),
        "compid": np.where(v2, col(6), col(4)),
        "signed": signed,
        "mavlink1": ~v2,
        "crc_len": hdr + plen - 1,  # bytes covered by the CRC, after the magic
    }


def _crc_table() -> np.ndarray:
    """Byte table of CRC-16/MCRF4XX (MAVLink's X.25: reflected polynomial 0x8408)."""
    table = np.zeros(256, dtype=np.uint16)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        table[i] = c
    return table


_CRC_TABLE = _crc_table()
_LOW_BYTE = 0 if sys.byteorder == "little" else 1  # index of a uint16's low byte in memory


def _crc_ok(arr: np.ndarray, fld: dict[str, np.ndarray]) -> np.ndarray:
    """X.25 CRC of every frame at once; True where it matches or the id is unknown.

    Frames are grouped by the number of bytes the CRC covers; each group's bytes are gathered
    into one (frames, length) matrix and the table-driven CRC runs along its columns, so the
    work is a few numpy operations per byte position per group.
    """
    n = fld["msgid"].shape[0]
    ok = np.ones(n, dtype=bool)
    if n == 0:
        return ok
    msgid = fld["msgid"]
    extra = np.where(msgid <= _MAX_MSGID, _CRC_EXTRA[np.minimum(msgid, _MAX_MSGID)], -1)
    known = np.flatnonzero(extra >= 0)
    cover_all = fld["crc_len"][known]
    for length in np.unique(cover_all):
        idx = known[cover_all == length]
        first = fld["frame_offset"][idx] + 1
        windows = np.lib.stride_tricks.sliding_window_view(arr, int(length))  # a view, no copy
        block = windows[first]  # (frames, length) uint8, one copy of the covered bytes
        crc = np.full(idx.size, 0xFFFF, dtype=np.uint16)
        for k in range(int(length)):
            crc = (crc >> 8) ^ np.take(_CRC_TABLE, crc.view(np.uint8)[_LOW_BYTE::2] ^ block[:, k])
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ extra[idx].astype(np.uint16)) & 0xFF]
        at = first + int(length)
        rx = arr[at].astype(np.uint16) | (arr[at + 1].astype(np.uint16) << 8)
        ok[idx] = crc == rx
    return ok


def _single_ok(buf: bytes, arr: np.ndarray, i: int, last_t_us: int | None) -> bool:
    """Strict check of one candidate record at ``i`` (used only while resynchronising):
    plausible stamp, sound header, known message id, CRC."""
    if i < 0 or i + STAMP_LEN > len(buf):
        return False
    t = int.from_bytes(buf[i : i + STAMP_LEN], "big")
    lo, hi = _PLAUSIBLE_US if last_t_us is None else (last_t_us - _RESYNC_PAST_US,
                                                     last_t_us + _RESYNC_FUTURE_US)
    if not lo <= t <= hi:
        return False
    offs, _, _ = _walk(buf, i, min(len(buf), i + _MAX_RECORD_LEN))  # this one record only
    if not offs:
        return False
    fld = _fields(arr, np.array(offs[:1], dtype=np.int64))
    mid = int(fld["msgid"][0])
    if mid > _MAX_MSGID or _CRC_EXTRA[mid] < 0:
        return False
    return bool(_crc_ok(arr, fld)[0])


def _resync(buf: bytes, arr: np.ndarray, start: int, last_t_us: int | None) -> int:
    """Offset of the next sound record after ``start`` (or len(buf) if none)."""
    n = len(buf)
    p = start + 1
    while p < n:
        q2 = buf.find(b"\xfd", p + STAMP_LEN)
        q1 = buf.find(b"\xfe", p + STAMP_LEN)
        cands = [q for q in (q1, q2) if q >= 0]
        if not cands:
            return n
        cand = min(cands) - STAMP_LEN
        if _single_ok(buf, arr, cand, last_t_us):
            return cand
        p = cand + 1
    return n


def scan_bytes(data: bytes, *, check_crc: bool = True) -> TlogScan:
    """Scan a tlog held in memory; never raises on bad content (defects are reported)."""
    buf = bytes(data)
    arr = np.frombuffer(buf, dtype=np.uint8)
    n = len(buf)
    parts: list[dict[str, np.ndarray]] = []
    defects: list[Defect] = []
    pos = 0
    last_t_us: int | None = None
    while pos < n:
        offs, stop, why = _walk(buf, pos, n)
        rec = np.array(offs, dtype=np.int64)
        fld = _fields(arr, rec) if rec.size else None
        if fld is not None and check_crc:
            ok = _crc_ok(arr, fld)
            if not ok.all():
                bad = int(np.argmin(ok))
                fld = {k: v[:bad] for k, v in fld.items()}
                stop, why = int(rec[bad]), "bad_crc"
        if fld is not None and fld["t_us"].size:
            parts.append(fld)
            last_t_us = int(fld["t_us"][-1])
        if why == "end":
            break
        nxt = _resync(buf, arr, stop, last_t_us)
        kind = "truncated_tail" if (why == "truncated" and nxt >= n) else why
        defects.append(Defect(stop, nxt - stop, kind))
        pos = nxt
    keys = ("t_us", "frame_offset", "frame_len_bytes", "msgid", "sysid", "compid", "signed", "mavlink1")
    if parts:
        cat = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    else:
        cat = {k: np.zeros(0, dtype=bool if k in ("signed", "mavlink1") else np.int64) for k in keys}
    return TlogScan(data=buf, defects=tuple(defects), **cat)


def scan_tlog(path: str | Path, *, check_crc: bool = True) -> TlogScan:
    """Read and scan a ``.tlog`` file; raise ValueError (one line) if it cannot be read."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"no such tlog: {p}") from None
    except IsADirectoryError:
        raise ValueError(f"{p} is a directory, not a tlog") from None
    except OSError as exc:
        raise ValueError(f"cannot read tlog {p}: {exc.strerror or exc}") from None
    return scan_bytes(data, check_crc=check_crc)


_SAT_V2 = struct.Struct("<IfffffffffBBB")  # SET_ATTITUDE_TARGET base payload, 39 bytes


def decode_set_attitude_target(frame: bytes) -> dict[str, object]:
    """Fields of one SET_ATTITUDE_TARGET frame (MAVLink 2 zero-truncation undone).

    Returns ``time_boot_ms``, ``q_wxyz``, ``omega_frd_rad_s`` (body rates), ``thrust_norm``,
    ``target_system``, ``target_component``, ``type_mask``; float values are the float32 sent.
    """
    if frame[0] == MAGIC_V2:
        payload = frame[HEADER_LEN_V2 : HEADER_LEN_V2 + frame[1]]
    else:
        payload = frame[HEADER_LEN_V1 : HEADER_LEN_V1 + frame[1]]
    payload = payload[: _SAT_V2.size].ljust(_SAT_V2.size, b"\0")
    v = _SAT_V2.unpack(payload)
    return {
        "time_boot_ms": v[0], "q_wxyz": v[1:5], "omega_frd_rad_s": v[5:8], "thrust_norm": v[8],
        "target_system": v[9], "target_component": v[10], "type_mask": v[11],
    }


_PROBE_BYTES = 64 * 1024  # how much of a candidate tlog is scanned to see it holds records


def require_frames(scan: TlogScan, path: str | Path) -> None:
    """Raise ValueError (one line) when ``scan`` holds no valid record: an empty file, or not a tlog."""
    if scan.n_frames:
        return
    if not scan.data:
        raise ValueError(f"{path} is empty (0 bytes): no flight recorded in it")
    raise ValueError(f"{path} is not a tlog: no valid record (8-byte UNIX microsecond stamp + "
                     f"MAVLink frame) in its {len(scan.data)} bytes")


def tlog_problem(path: Path) -> str | None:
    """Why ``path`` is no usable tlog (``"empty"``, ``"not a tlog"``, unreadable), or None.

    Only the first 64 KiB are scanned: enough to find records in any real tlog.
    """
    try:
        with path.open("rb") as fh:
            head = fh.read(_PROBE_BYTES)
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    if not head:
        return "empty"
    return None if scan_bytes(head).n_frames else "not a tlog"


@dataclass(frozen=True, slots=True)
class TlogChoice:
    """The tlog FLIGHT names, and for a directory a line saying which file was chosen and why."""

    path: Path
    note: str | None = None


def choose_tlog(flight: str | Path) -> TlogChoice:
    """FLIGHT as given on the command line: a ``.tlog`` file, or a directory holding some.

    A directory resolves to its newest *usable* tlog: empty files (a failed connect used to
    leave one) and files without a valid record are skipped, and the note names the choice and
    the skipped files. ValueError (one line) when there is none.
    """
    p = Path(flight)
    if p.is_dir():
        tlogs = sorted(p.glob("*.tlog"), key=lambda q: (q.stat().st_mtime, q.name), reverse=True)
        if not tlogs:
            raise ValueError(f"no .tlog in directory {p}")
        skipped: list[str] = []
        for cand in tlogs:
            why = tlog_problem(cand)
            if why is None:
                note = f"{p}: using {cand.name} (newest usable of {len(tlogs)} .tlog files)"
                if skipped:
                    note += "; skipped " + ", ".join(skipped)
                return TlogChoice(cand, note)
            skipped.append(f"{cand.name} ({why})")
        raise ValueError(f"no usable .tlog in directory {p}: " + ", ".join(skipped))
    if not p.exists():
        raise ValueError(f"no such tlog: {p}")
    return TlogChoice(p)


def resolve_tlog(flight: str | Path) -> Path:
    """The path of :func:`choose_tlog` (the note is for commands that print it)."""
    return choose_tlog(flight).path
