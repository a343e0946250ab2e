"""Flight recorder: a MAVLink ``.tlog`` plus a JSON-lines sidecar, written as they happen.

Why this shape:

* ``.tlog`` is what MAVProxy and pymavlink write and read: each record is an 8-byte
  big-endian UNIX timestamp in microseconds followed by one raw MAVLink frame, so
  ``mavutil.mavlink_connection(path)`` (and every GCS log viewer) reads ours.
* The sidecar (``.jsonl``) holds what a tlog cannot: one ``"tx"`` record per transmitted
  frame with its cause (trigger, keep-alive, entry, heartbeat, command) and its index
  in the tlog; one ``"step"`` record per control step with the controller's signals;
  free-form ``"event"`` records.
* Step signals are written with 6 significant digits (``STEP_SIGNIFICANT_DIGITS``; their
  times ``t_s`` / ``dt_s`` exactly): they feed figures and summaries, and a float's full
  17-digit ``repr`` made the step records 57 % of a demo's sidecar. Everything replay
  ``--verify`` re-runs (``flight_input``, ``flight_setpoint`` events) is written exactly.
* Both files are opened unbuffered and each record goes out in one ``write`` call, so
  the data is in the kernel as soon as the call returns: a ``kill -9`` loses at most
  the record being written. No fsync: surviving a power cut is not the goal.
* A write error (full disk, yanked card) is logged once, stops recording and never
  raises into the flight loop; the vehicle must not depend on the logger.
* A run that never heard the autopilot (failed connect) leaves nothing behind:
  :meth:`FlightRecorder.discard_if_nothing_heard` removes the files this recorder created
  (an empty tlog after each failed connect was all a user found, and replay picked it).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import struct
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO, Literal

logger = logging.getLogger(__name__)

TLOG_STAMP = struct.Struct(">Q")  # microseconds since the UNIX epoch, big-endian
STEP_SIGNIFICANT_DIGITS = 6  # of a step signal's floats: 1e-6 relative, far below any figure's pixel
EXACT_STEP_KEYS = frozenset({"t_s", "dt_s"})  # step signals written exactly (times, s)


def _plain(value: Any, digits: int | None = None) -> Any:
    """JSON-friendly copy: arrays -> lists, non-finite floats -> None, tuples -> lists.

    ``digits``: round floats to that many significant digits (mapping keys in
    ``EXACT_STEP_KEYS`` excepted); None keeps them exact.
    """
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        return value if digits is None else float(f"{value:.{digits}g}")
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, Mapping):
        return {str(k): _plain(v, None if k in EXACT_STEP_KEYS else digits) for k, v in value.items()}
    if hasattr(value, "_asdict"):  # NamedTuple
        return _plain(value._asdict(), digits)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value), digits)
    if hasattr(value, "tolist"):  # numpy array or scalar
        return _plain(value.tolist(), digits)
    if isinstance(value, (list, tuple)):
        return [_plain(v, digits) for v in value]
    try:
        return _plain(float(value), digits)
    except (TypeError, ValueError):
        return str(value)


class FlightRecorder:
    """Writes tlog and sidecar records; every public method is safe to call in flight.

    Build with :func:`open_recorder` (or pass already-open binary files, for tests).
    ``clock`` returns UNIX time in seconds and stamps records given no time.
    """

    def __init__(
        self,
        tlog: BinaryIO,
        sidecar: BinaryIO,
        *,
        clock: Callable[[], float] = time.time,
        tlog_path: Path | None = None,
        sidecar_path: Path | None = None,
        created: tuple[Path, ...] = (),
    ) -> None:
        self._tlog = tlog
        self._sidecar = sidecar
        self._clock = clock
        self.tlog_path = tlog_path
        self.sidecar_path = sidecar_path
        self.error: str | None = None
        self._created = created  # files and directories this recorder made, deepest last
        self.frames_written = 0
        self.rx_frames_written = 0
        self.records_written = 0
        self.records_dropped = 0

    @property
    def failed(self) -> bool:
        """True once a write error stopped recording."""
        return self.error is not None

    def record_frame(
        self,
        frame: bytes,
        direction: Literal["rx", "tx"],
        cause: str | None = None,
        t_unix_s: float | None = None,
    ) -> None:
        """Append one MAVLink frame to the tlog; a ``tx`` frame also gets a sidecar line."""
        if self.error is not None:
            return
        t = self._clock() if t_unix_s is None else t_unix_s
        try:
            stamp = TLOG_STAMP.pack(round(t * 1e6))
        except (struct.error, ValueError, OverflowError):
            self.records_dropped += 1
            return
        if not self._write(self._tlog, stamp + bytes(frame)):
            return
        self.frames_written += 1
        if direction == "rx":
            self.rx_frames_written += 1
        if direction == "tx":
            msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16) if len(frame) >= 10 else -1
            seq = frame[4] if len(frame) >= 5 else -1
            self._line(
                {"k": "tx", "t": t, "cause": cause, "msgid": msgid, "seq": seq,
                 "tlog_index": self.frames_written - 1}
            )

    def record_step(self, signals: Any, t_s: float | None = None) -> None:
        """One control step: ``signals`` is a mapping, NamedTuple or dataclass of values.

        ``t_s`` is the step's own time (e.g. vehicle time in s); the wall time is added.
        Floats are kept to ``STEP_SIGNIFICANT_DIGITS`` (times exactly).
        """
        if self.error is not None:
            return
        self._line({"k": "step", "t": self._clock(), "t_s": _plain(t_s),
                    "signals": _plain(signals, STEP_SIGNIFICANT_DIGITS)}, plain=True)

    def record_event(self, kind: str, **fields: Any) -> None:
        """A free-form record (mode change, command result, warning ...)."""
        if self.error is not None:
            return
        self._line({"k": "event", "t": self._clock(), "kind": kind, **fields})

    def close(self) -> None:
        """Close both files; errors on close are logged, never raised."""
        for f in (self._tlog, self._sidecar):
            try:
                f.close()
            except OSError as exc:  # pragma: no cover - depends on the OS
                logger.warning("flight recorder: error closing log: %s", exc)

    def discard_if_nothing_heard(self) -> bool:
        """Close; if no frame was received, remove what this recorder created. True if removed.

        For a run that failed before hearing anything: its log holds our own heartbeats and
        the configuration, nothing to analyse. Files that existed before (appended to) and
        directories that are not empty are left alone.
        """
        self.close()
        if self.rx_frames_written:
            return False
        for path in reversed(self._created):  # files first, then the directories they were in
            try:
                if path.is_dir():
                    path.rmdir()
                else:
                    path.unlink(missing_ok=True)
            except OSError:  # not empty, or already gone
                pass
        return True

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals
    def _line(self, record: Mapping[str, Any], plain: bool = False) -> None:
        """Write ``record`` as one JSON line (``plain``: it is JSON-friendly already)."""
        try:
            text = json.dumps(record if plain else _plain(record), separators=(",", ":"),
                              allow_nan=False)
        except (TypeError, ValueError, RecursionError):
            self.records_dropped += 1
            return
        if self._write(self._sidecar, (text + "\n").encode()):
            self.records_written += 1

    def _write(self, f: BinaryIO, data: bytes) -> bool:
        try:
            view = memoryview(data)
            while view:  # an unbuffered file may write less than asked
                written = f.write(view)
                if written == 0:
                    raise OSError("log file accepted no bytes")
                view = view[written if written is not None else len(view) :]
            f.flush()
            return True
        except Exception as exc:  # noqa: BLE001 - disk full, I/O error, closed file: stop
            self._fail(exc)
            return False

    def _fail(self, exc: BaseException) -> None:
        self.error = f"{type(exc).__name__}: {exc}"
        logger.error("flight recorder stopped, flight continues: %s", self.error)
        for f in (self._tlog, self._sidecar):
            try:
                f.close()
            except Exception:  # noqa: BLE001, S110 - already failed and logged once
                pass


def open_recorder(
    tlog_path: str | Path,
    sidecar_path: str | Path | None = None,
    *,
    clock: Callable[[], float] = time.time,
) -> FlightRecorder:
    """Create (or append to) ``tlog_path`` and its sidecar (default: same stem, ``.jsonl``).

    Raises OSError if the files cannot be opened at all: that happens before flight,
    where failing loudly is right.
    """
    tlog_p = Path(tlog_path)
    side_p = Path(sidecar_path) if sidecar_path is not None else tlog_p.with_suffix(".jsonl")
    created: list[Path] = []
    for parent in (tlog_p.parent, side_p.parent):
        missing = [d for d in (parent, *parent.parents) if not d.exists()]
        parent.mkdir(parents=True, exist_ok=True)
        created += [d for d in reversed(missing) if d not in created]  # outermost first
    created += [f for f in (tlog_p, side_p) if not f.exists()]
    tlog = open(tlog_p, "ab", buffering=0)
    try:
        sidecar = open(side_p, "ab", buffering=0)
    except OSError:
        tlog.close()
        raise
    return FlightRecorder(tlog, sidecar, clock=clock, tlog_path=tlog_p, sidecar_path=side_p,
                          created=tuple(created))


def open_recorder_in(
    directory: str | Path,
    stem: str | None = None,
    *,
    clock: Callable[[], float] = time.time,
) -> FlightRecorder:
    """Open ``DIR/STEM.tlog`` and ``DIR/STEM.jsonl``; STEM defaults to the UTC start time."""
    if stem is None:
        stem = "flight-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime(clock()))
    base = Path(directory) / stem
    return open_recorder(base.with_suffix(".tlog"), base.with_suffix(".jsonl"), clock=clock)
