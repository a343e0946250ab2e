"""The asyncio flight loop of ``companion run`` / ``demo`` / ``identify``: link <-> session <-> core.

:class:`FlightLoop` only shuttles: a datagram in -> ``session.receive_datagram`` -> events ->
``FlightCore.feed`` -> actions -> session -> datagrams out, one datagram at a time so a state
sample that triggers a setpoint is answered before the next one is read.  The session's timers
(heartbeat, command retries) run on the event loop's monotonic clock; the control dt comes only
from the autopilot's timestamps inside the core.  Every input fed to the core is written to the
sidecar first (``flight_input``), every setpoint it decides too (``flight_setpoint``): see
companion/flight/inputs.py for the format and ``companion.flight.rerun`` to replay it.

It was one function of closures (app.fly); as an object each part is a method: ``run`` (the
loop), ``_receive`` (one wake-up), ``_feed`` (one input), ``_execute`` (one action), ``_flush``
(datagrams out) and ``_check_timeouts``.  :func:`fly` keeps the old call.
"""

from __future__ import annotations

import asyncio
import gc
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from companion.flight import (
    ClockTick,
    CommandAction,
    FinishedAction,
    FlightCore,
    NoteAction,
    SetpointAction,
    StepAction,
    StopRequest,
    encode_input,
    is_flight_input,
    start_record,
)
from companion.flight.clock import AutopilotClock
from companion.flightlog.recorder import FlightRecorder
from companion.io.links import Link
from companion.link import events as ev
from companion.link.session import OffboardSession

TICK_S = 0.01  # session timers run at least this often (wall time), s
MAX_BATCH = 64  # datagrams decoded together when a backlog is found
STALE_MS = 50  # state samples this much older than the newest in a backlog are skipped, ms
REBOOT_WATCH_S = 0.5  # after an unplanned end, listen this long (wall) for a rebooted autopilot, s
SET_ATTITUDE_TARGET_ID = 82


def tick_period_s(bridge_hz: float) -> float:
    """How long the loop waits for a datagram before a timer wake-up (wall time), s.

    The controller steps between state samples only at wake-ups ([predictor] bridge_hz), so
    the wait must not be longer than the bridge's period: with TICK_S alone a bridge_hz above
    100 Hz was silently held to 90-125 steps per second (measured).
    """
    return min(TICK_S, 1.0 / bridge_hz) if bridge_hz > 0.0 else TICK_S


class NoAutopilotError(RuntimeError):
    """No autopilot heartbeat (or no state stream) within the timeout; one-line message."""


@dataclass
class RunStats:
    """What the edge measured: bytes, frames, refusals, and trigger-to-send latency."""

    bytes_sent: int = 0
    setpoint_bytes: int = 0
    setpoints_transmitted: int = 0
    setpoints_refused: int = 0
    state_samples_skipped: int = 0  # superseded in a backlog, never fed (see _stale_samples)
    frames_received: int = 0
    # receive of the state datagram -> sendto of the setpoint it caused, by cause, microseconds
    latency_by_cause_us: dict[str, list[float]] = field(default_factory=dict)

    @property
    def latency_us(self) -> list[float]:
        """Trigger-caused setpoints (rule (36)) only."""
        return self.latency_by_cause_us.get("trigger", [])
    warnings: list[str] = field(default_factory=list)
    autopilot_rebooted: bool = False  # time_boot_ms started over (seen in flight or just after)
    heartbeat_gaps: int = 0  # heartbeat timeouts while the autopilot's state stream still flowed
    bytes_received: int = 0  # every datagram read from the autopilot link (the downlink)
    wall_s: float = 0.0  # loop time from the start of fly() to its end: the byte rates' base, s


class FlightLoop:
    """One flight over one link (plus an optional reference link); see the module docstring.

    ``stop`` (set by Ctrl-C / SIGTERM) is handed to the core once as a StopRequest: it lands.
    ``hard_timeout_s`` (wall) is a last resort for a silent autopilot after take-off.
    ``signing_clock`` (when the session's codec signs): the MAVLink 2 signing timestamp now
    (10 us units); it moves the codec's signing clock forward before every batch of sends (the
    codec reads no clock).  ``on_tick`` (if given) is called once per wake-up with the loop,
    after the core has been fed: the live status line reads ``core``, ``stats`` and ``extra``
    there (companion/status.py); it must not raise.
    """

    def __init__(self, link: Link, session: OffboardSession, core: FlightCore,
                 recorder: FlightRecorder, stop: asyncio.Event, *, connect_timeout_s: float,
                 state_timeout_s: float = 10.0, reference_link: Link | None = None,
                 say: Callable[[str], None] = lambda text: None,
                 hard_timeout_s: float | None = None,
                 signing_clock: Callable[[], int] | None = None,
                 on_tick: Callable[[FlightLoop], None] | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.link = link
        self.session = session
        self.core = core
        self.recorder = recorder
        self.stop = stop
        self.connect_timeout_s = connect_timeout_s
        self.state_timeout_s = state_timeout_s
        self.reference_link = reference_link
        self.say = say
        self.hard_timeout_s = hard_timeout_s
        self.signing_clock = signing_clock
        self.on_tick = on_tick
        # the companion's monotonic clock, s: the event loop's, or a simulation's virtual one
        # (companion/sim/linked.py drives :meth:`process` itself)
        self.clock = clock if clock is not None else (lambda: asyncio.get_running_loop().time())
        self.stats = RunStats()
        self.seq = 0  # index of the next input fed to the core (the sidecar's seq)
        self.stop_sent = False
        self.ap_clock = AutopilotClock()  # the autopilot's time between samples ([predictor] bridge_hz)
        self.last_tick_s: float | None = None
        self.tick_s = tick_period_s(core.bridge_hz)  # the timer's wake-up period (wall), s
        # the autopilot link is read directly (one wake-up per datagram); a reference link, if
        # any, through a reader task into a deque the loop drains (target reports are timestamped)
        self._ref_pending: deque[Any] = deque()
        self.t0_s = 0.0  # loop time at the start, s
        self.last_signals: dict[str, Any] | None = None  # the newest control step's signals
        # optional fields of the live status line (companion/status.py), written by whoever
        # measures them: "link_share" (0..1 of the link's capacity), "delay_ms" (loop delay),
        # or any other name: value; absent fields are not shown
        self.status_extra: dict[str, Any] = {}

    # ================================================================ the loop
    async def run(self) -> RunStats:
        """Fly until the core finishes; raise NoAutopilotError on no autopilot."""
        loop = asyncio.get_running_loop()
        pumps = [asyncio.create_task(_pump(self.reference_link, self._ref_pending))] \
            if self.reference_link is not None else []
        self.begin()
        # Everything alive now (modules, dialect tables, PROJ) lives for the whole flight: move it
        # out of the collector's sight, so a full collection in flight scans only what the flight
        # made (a full collection of it all took 12-46 ms here: 0.06-0.23 s of a 5x-speed mock).
        gc.collect()
        gc.freeze()
        try:
            while self.core.phase != "done":
                await self._receive(loop)
                if self.on_tick is not None:
                    self.on_tick(self)
                if self._check_timeouts(loop.time() - self.t0_s):
                    break
            finished = self.core.finished
            if finished is not None and not finished.ok and not self.stats.autopilot_rebooted \
                    and not getattr(self.core, "landed", False):  # landed: no restart to tell
                await _watch_for_reboot(self.link, self.session, self.stats, self.say)
        finally:
            for task in pumps:
                task.cancel()
            gc.unfreeze()
            self.end()
        return self.stats

    def begin(self) -> None:
        """The flight's start: its time base and the sidecar's first record."""
        self.t0_s = self.clock()
        self.recorder.record_event("flight_start", **start_record(self.core.cfg, self.core.opt))

    def end(self) -> None:
        """The flight's end: what is queued goes out, the link's summary is recorded."""
        self._flush()
        self.stats.wall_s = self.clock() - self.t0_s
        self.recorder.record_event("link_summary", **self.session.timesync.summary())

    async def _receive(self, loop: asyncio.AbstractEventLoop) -> None:
        """One wake-up: a datagram (or a backlog, or a tick), its events fed, datagrams out."""
        link, session = self.link, self.session
        if self.signing_clock is not None:
            session.codec.advance_signing_clock(self.signing_clock())
        data = link.recv_nowait()
        is_ref = False
        if data is None and self._ref_pending:
            data, is_ref = self._ref_pending.popleft(), True
        if data is None:
            try:
                data = await asyncio.wait_for(link.recv(), self.tick_s)
            except TimeoutError:
                data = None
            except ConnectionError as exc:  # a stream ended (device gone, server closed)
                raise NoAutopilotError(f"link {link.url} closed ({exc})") from None
        batch = [data] if data is not None else []
        if data is not None and not is_ref:  # a backlog (after a stall): decode it all,
            while len(batch) < MAX_BATCH and (more := link.recv_nowait()) is not None:
                batch.append(more)  # then control on its newest state only
        self.process([d.data for d in batch], is_ref, [d.addr for d in batch])

    def process(self, batch: list[bytes], is_ref: bool = False,
                addrs: list[Any] | None = None) -> None:
        """One wake-up's work on the datagrams read (none: a tick): decode, feed, send."""
        link, session, stats = self.link, self.session, self.stats
        t_rx = time.perf_counter()  # the datagram leaves the endpoint's queue
        now = self.clock()
        data = batch[0] if batch else None
        for i, dgram in enumerate(batch):
            if not is_ref:
                stats.bytes_received += len(dgram)
            result = session.receive_datagram(dgram, now)
            stats.frames_received += len(result.frames)
            for frame in result.frames:
                self.recorder.record_frame(frame.frame, "rx")
            if result.from_autopilot and not is_ref and addrs is not None:
                link.set_peer(addrs[i])
        session.tick(now)
        events = session.events()
        if self._synced_clock() and self.core.bridge_hz > 0.0 and \
                any(isinstance(e, ev.LocalPosition) for e in events):
            # the autopilot's time now, not the last tick's, for this batch's samples
            t_ap = self.ap_clock.now(self.clock(), self.session.timesync.local_to_remote)
            if t_ap is not None:
                self._feed(ClockTick(t_ap, step=False), None)
        stale = _stale_samples(events)
        stats.state_samples_skipped += len(stale)
        for i, event in enumerate(events):
            if i in stale:
                continue
            if isinstance(event, ev.LocalPosition):
                self.ap_clock.observe(event.time_boot_ms / 1000.0, now)
            if isinstance(event, ev.AutopilotRebooted):
                stats.autopilot_rebooted = True
            if is_flight_input(event):
                self._feed(event, t_rx if data is not None and not is_ref else None)
            elif isinstance(event, ev.LinkWarning):
                if event.kind == "heartbeat_gap":
                    stats.heartbeat_gaps += event.count
                self.recorder.record_event("link_warning", warning=event.kind, count=event.count)
        self._tick(self.clock())
        if self.stop.is_set() and not self.stop_sent:
            self.stop_sent = True
            self._feed(StopRequest("interrupted"), None)
        self._flush()

    def _synced_clock(self) -> bool:
        """Run on the TIMESYNC clock ([predictor] link_delay = "uplink", once converged)."""
        return self.core.cfg.predictor.link_delay == "uplink" and self.session.timesync.converged

    def _tick(self, wall_s: float) -> None:
        """Between state samples: a step on the predictor's bridge ([predictor] bridge_hz),
        at the autopilot's time now (TIMESYNC's once converged, else the samples')."""
        bridge_hz = self.core.bridge_hz
        to_remote = self.session.timesync.local_to_remote if self._synced_clock() else None
        if bridge_hz > 0.0 and (t_ap := self.ap_clock.now(wall_s, to_remote)) is not None and \
                (self.last_tick_s is None or t_ap - self.last_tick_s >= 1.0 / bridge_hz):
            self.last_tick_s = t_ap
            self._feed(ClockTick(t_ap), None)

    def _check_timeouts(self, elapsed_s: float) -> bool:
        """Raise on no autopilot / no state stream; True when the wall-clock limit is reached."""
        phase = self.core.phase
        if phase == "connect" and elapsed_s > self.connect_timeout_s:
            raise NoAutopilotError(f"no autopilot heartbeat on {self.link.url} within "
                                   f"{self.connect_timeout_s:g} s")
        if phase == "streams" and elapsed_s > self.connect_timeout_s + self.state_timeout_s:
            raise NoAutopilotError("autopilot heard, but no LOCAL_POSITION_NED / "
                                   f"ATTITUDE_QUATERNION within {self.state_timeout_s:g} s")
        if self.hard_timeout_s is not None and elapsed_s > self.hard_timeout_s:
            self.stats.warnings.append(f"wall-clock limit of {self.hard_timeout_s:g} s reached")
            self.say(f"ended: wall-clock limit of {self.hard_timeout_s:g} s reached")
            return True
        return False

    # ================================================================ one input, one action
    def _feed(self, event: Any, t_rx: float | None) -> None:
        """Feed one input; setpoints go out first, the sidecar records right after."""
        records: list[tuple[str, dict[str, Any]]] = [("flight_input", encode_input(event))]
        for action in self.core.feed(event):
            self._execute(action, t_rx, records)
        for kind, fields in records:
            if kind == "step":
                self.recorder.record_step(fields["signals"], t_s=fields["t_s"])
            else:
                self.recorder.record_event(kind, seq=self.seq, **fields)
        self.seq += 1

    def _execute(self, action: Any, t_rx: float | None,
                 records: list[tuple[str, dict[str, Any]]]) -> None:
        session = self.session
        now = self.clock()
        if isinstance(action, SetpointAction):
            if not session.send_attitude_target(action.omega_frd_rad_s, action.thrust_norm,
                                                action.cause, now):
                self.stats.setpoints_refused += 1
            self._flush(t_rx, action.cause if action.cause != "entry" else None)
            records.append(("flight_setpoint", {
                "t_s": action.t_s, "omega_frd_rad_s": action.omega_frd_rad_s,
                "thrust_norm": action.thrust_norm, "cause": action.cause}))
        elif isinstance(action, CommandAction):
            {"offboard": session.set_mode_offboard, "arm": session.arm,
             "land": session.set_mode_land, "hold": session.set_mode_hold,
             "version": session.request_autopilot_version}[action.name](now)
        elif isinstance(action, StepAction):
            self.last_signals = action.signals
            records.append(("step", {"t_s": action.t_s, "signals": action.signals}))
        elif isinstance(action, NoteAction):
            records.append(("note", {"note": action.kind, "text": action.text}))
            self.say(action.text)
            if action.kind == "warning":
                self.stats.warnings.append(action.text)
        elif isinstance(action, FinishedAction):
            records.append(("finished", {"ok": action.ok, "reason": action.reason}))
            self.say(("done: " if action.ok else "ended: ") + action.reason)

    def _flush(self, t_rx: float | None = None, cause: str | None = None) -> None:
        """Send what the session queued; count setpoints, bytes and trigger-to-send latency."""
        stats = self.stats
        for out in self.session.datagrams_to_send():
            if self.link.send(out.data):
                if out.msgid == SET_ATTITUDE_TARGET_ID:
                    if t_rx is not None and cause is not None:
                        stats.latency_by_cause_us.setdefault(cause, []).append(
                            (time.perf_counter() - t_rx) * 1e6)
                    stats.setpoint_bytes += len(out.data)
                    stats.setpoints_transmitted += 1
                self.recorder.record_frame(out.data, "tx", cause=out.cause)
                stats.bytes_sent += len(out.data)


async def fly(link: Link, session: OffboardSession, core: FlightCore, recorder: FlightRecorder,
              stop: asyncio.Event, **kwargs: Any) -> RunStats:
    """Run the flight until the core finishes (see :class:`FlightLoop` for the keywords)."""
    return await FlightLoop(link, session, core, recorder, stop, **kwargs).run()


def _stale_samples(events: list[Any], max_age_ms: int = STALE_MS) -> set[int]:
    """Indices of state samples more than ``max_age_ms`` older than the newest of their kind.

    Why: after a stall of the companion (an OS scheduling hiccup on a loaded machine) the socket
    holds a backlog; stepping the controller on every old sample would answer the vehicle late,
    sample after sample, until the backlog is gone.  Fresh state is worth more than stale state:
    the old samples are never fed (so the sidecar's inputs are still exactly what the core saw)
    and the next dt is clamped to dt_max_s as usual.  A simulator's normal bursts (a few samples
    10 ms apart) are younger than ``max_age_ms`` and all fed.
    """
    newest: dict[type, int] = {}
    for event in events:
        if isinstance(event, (ev.LocalPosition, ev.AttitudeQuaternion)):
            kind = type(event)
            newest[kind] = max(newest.get(kind, event.time_boot_ms), event.time_boot_ms)
    return {i for i, event in enumerate(events)
            if isinstance(event, (ev.LocalPosition, ev.AttitudeQuaternion))
            and event.time_boot_ms < newest[type(event)] - max_age_ms}


async def _watch_for_reboot(link: Link, session: OffboardSession, stats: RunStats,
                            say: Callable[[str], None], watch_s: float = REBOOT_WATCH_S) -> None:
    """After an unplanned end, listen (only) for ``watch_s``: was it a restarted autopilot?

    A restarted PX4 may be heard first by its heartbeat (mode HOLD, disarmed: the core ends on
    "left OFFBOARD") and only then by telemetry whose time_boot_ms started over.  The core is
    done and is fed nothing more; nothing is sent (the session's queued frames are dropped), so
    this only improves what the run reports.
    """
    loop = asyncio.get_running_loop()
    end = loop.time() + watch_s
    while (left := end - loop.time()) > 0:
        try:
            dgram = await asyncio.wait_for(link.recv(), left)
        except (TimeoutError, ConnectionError):
            break
        session.receive_datagram(dgram.data, loop.time())
        if any(isinstance(e, ev.AutopilotRebooted) for e in session.events()):
            stats.autopilot_rebooted = True
            say("the autopilot restarted (time_boot_ms started over); not re-arming or "
                "re-entering OFFBOARD")
            break
    session.datagrams_to_send()  # drop: after the end nothing more is transmitted


async def _pump(link: Link, pending: deque[Any]) -> None:
    """Move datagrams of a secondary link into ``pending`` (drained by the flight loop)."""
    while True:
        try:
            pending.append(await link.recv())
        except ConnectionError:
            return
