"""The live status line of ``companion run`` / ``demo`` on stderr (issue 14 item 6).

While it flies: phase, mode, tracking error, setpoints per second and, when someone measured
them, the link's share and the loop delay.  On a terminal one line is rewritten in place
(``\\r`` + erase to the end of the line, at most ``TTY_PERIOD_S`` apart); when stderr is a file or
a pipe, a plain line every ``PLAIN_PERIOD_S`` (``companion: status ...``), so logs stay readable.
The notes of the flight (phase changes, warnings) go through :meth:`StatusLine.note`, which
clears the in-place line first.  ``--quiet`` switches all of it off.  Nothing here reaches stdout,
so ``--json`` stays one JSON object.

The hook for figures measured elsewhere: :attr:`companion.flightloop.FlightLoop.status_extra`,
a dict of optional fields (``link_share`` 0..1, ``delay_ms``, or any other ``name: value``):
whoever measures one writes it there; the line shows what is present and leaves out the rest.
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from collections.abc import Mapping
from typing import Any, TextIO

TTY_PERIOD_S = 0.1  # in-place redraws at most this often (wall), s
PLAIN_PERIOD_S = 1.0  # one plain line this often when stderr is no terminal (wall), s
RATE_WINDOW_S = 2.0  # setpoints per second over this sliding window (wall), s
CLEAR = "\r\x1b[K"  # carriage return + erase to the end of the line (ANSI)
# the flight core's waiting phases, said as what they wait for
PHASE_TEXT = {"connect": "waiting for the autopilot", "streams": "waiting for its state stream",
              "target": "waiting for the target"}


def format_status(fields: Mapping[str, Any]) -> str:
    """One line from the fields; ``None`` (or absent) fields are left out.

    Known fields, in this order: ``phase``, ``mode``, ``error_m`` (||e_p||, m), ``setpoints_per_s``,
    ``link_share`` (fraction of the link's capacity used, 0..1), ``delay_ms``; then any other
    field as ``name=value``.
    """
    parts: list[str] = []
    known = ("phase", "mode", "error_m", "setpoints_per_s", "link_share", "delay_ms")
    if fields.get("phase"):
        parts.append(str(fields["phase"]))
    if fields.get("mode"):
        parts.append(f"mode {fields['mode']}")
    err = fields.get("error_m")
    if isinstance(err, (int, float)) and math.isfinite(err):
        parts.append(f"error {err:.3f} m")
    rate = fields.get("setpoints_per_s")
    if isinstance(rate, (int, float)) and math.isfinite(rate):
        parts.append(f"{rate:.1f} setpoints/s")
    share = fields.get("link_share")
    if isinstance(share, (int, float)) and math.isfinite(share):
        parts.append(f"link {100.0 * share:.0f} %")
    delay = fields.get("delay_ms")
    if isinstance(delay, (int, float)) and math.isfinite(delay):
        parts.append(f"delay {delay:.1f} ms")
    for key, value in fields.items():
        if key in known or value is None:
            continue
        parts.append(f"{key}={value:.4g}" if isinstance(value, float) else f"{key}={value}")
    return ", ".join(parts)


def loop_fields(loop: Any) -> dict[str, Any]:
    """The status fields of a :class:`companion.flightloop.FlightLoop` now (no rate: see
    :class:`StatusLine`)."""
    core = loop.core
    phase = PHASE_TEXT.get(core.phase, core.phase)
    if phase == "flying" and core.sub_phase:
        phase = f"flying/{core.sub_phase}"
    fields: dict[str, Any] = {"phase": phase, "mode": core.mode}
    sig = loop.last_signals
    e = sig.get("e_p_m") if sig else None
    if e is not None and phase.startswith("flying"):
        fields["error_m"] = math.sqrt(sum(x * x for x in e))
    fields.update(loop.status_extra)
    return fields


class StatusLine:
    """Writes the status line and the flight's notes to ``stream`` (see the module docstring).

    ``tty`` None: ask the stream.  Time is passed in (``now_s``, wall seconds from the edge).
    """

    def __init__(self, stream: TextIO, prefix: str = "companion", *, tty: bool | None = None,
                 period_s: float | None = None) -> None:
        self.stream = stream
        self.prefix = prefix
        self.tty = bool(stream.isatty()) if tty is None else tty
        self.period_s = period_s if period_s is not None else \
            (TTY_PERIOD_S if self.tty else PLAIN_PERIOD_S)
        self._last_s: float | None = None
        self._drawn = False  # an in-place line is on the terminal now
        self._sent: deque[tuple[float, int]] = deque()

    def note(self, text: str) -> None:
        """A line of its own (a phase change, a warning): above the status line."""
        self._clear()
        self.stream.write(f"{self.prefix}: {text}\n")
        self.stream.flush()

    def rate(self, now_s: float, setpoints_total: int) -> float | None:
        """Setpoints per second over the last ``RATE_WINDOW_S`` (None until two samples);
        samples closer than 0.1 s to the previous one are not kept."""
        if not self._sent or now_s - self._sent[-1][0] >= 0.1:
            self._sent.append((now_s, setpoints_total))
        while len(self._sent) > 2 and now_s - self._sent[1][0] >= RATE_WINDOW_S:
            self._sent.popleft()
        (t0, n0), (t1, n1) = self._sent[0], self._sent[-1]
        return (n1 - n0) / (t1 - t0) if t1 > t0 else None

    def due(self, now_s: float) -> bool:
        return self._last_s is None or now_s - self._last_s >= self.period_s - 1e-9

    def show(self, now_s: float, fields: Mapping[str, Any]) -> None:
        """Draw (terminal) or print (plain) the line when due."""
        if not self.due(now_s):
            return
        self._last_s = now_s
        line = format_status(fields)
        if self.tty:
            self.stream.write(f"{CLEAR}{self.prefix}: {line}")
            self._drawn = True
        else:
            self.stream.write(f"{self.prefix}: status {line}\n")
        self.stream.flush()

    def tick(self, loop: Any) -> None:
        """``FlightLoop.on_tick``: the rate from the loop's counters, then :meth:`show`."""
        now = asyncio.get_running_loop().time()
        rate = self.rate(now, loop.stats.setpoints_transmitted)
        if self.due(now):  # the fields only when the line is drawn: tick runs per datagram
            fields = loop_fields(loop)
            fields.setdefault("setpoints_per_s", rate)
            self.show(now, fields)

    def close(self) -> None:
        """Leave the terminal on a fresh line."""
        self._clear()

    def _clear(self) -> None:
        if self._drawn:
            self.stream.write(CLEAR)
            self._drawn = False
