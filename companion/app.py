"""The asyncio edge of ``companion run``: link(s) (UDP, TCP or serial: companion/io/links.py) <->
session <-> flight core -> recorder.

Everything is passed in (links, session, core, recorder, stop event), so tests and the demo wire
their own.  The loop only shuttles: a datagram in -> ``session.receive_datagram`` -> events ->
``FlightCore.feed`` -> actions -> session -> datagrams out, one datagram at a time so a state
sample that triggers a setpoint is answered before the next one is read.  The session's timers
(heartbeat, command retries) run on the event loop's monotonic clock; the control dt comes only
from the autopilot's timestamps inside the core.  Every input fed to the core is written to the
sidecar first (``flight_input``), every setpoint it decides too (``flight_setpoint``): see
companion/flight/inputs.py for the format and ``companion.flight.rerun`` to replay it.

:func:`run_flight` is ``companion run`` as a function (open links, build the parts, fly,
summarise); ``companion demo`` calls the same function.  Failures the user can cause (bad URL,
busy port, no autopilot) are :class:`RunError` / ValueError with a one-line message.

Faults the edge handles (issue 7): with ``RunRequest.signing_key`` every frame sent is MAVLink 2
signed (the codec's signing clock is moved from the wall clock before each batch, 10 us units) and
with ``require_signed_telemetry`` unsigned frames are dropped and counted by the codec; a heartbeat
timeout while the autopilot's state stream still flows is a lossy link, not a lost autopilot (the
session decides so and warns ``heartbeat_gap``, summed here as ``heartbeat_gaps``); after an
unplanned end the edge listens a moment longer (sending nothing) to tell a restarted autopilot
(time_boot_ms started over) apart.
"""

from __future__ import annotations

import asyncio
import gc
import signal
import statistics
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.config import Config
from companion.flight import (
    ClockTick,
    CommandAction,
    FinishedAction,
    FlightCore,
    FlightOptions,
    NoteAction,
    SetpointAction,
    StepAction,
    StopRequest,
    encode_input,
    is_flight_input,
    start_record,
)
from companion.flight.clock import AutopilotClock
from companion.flightlog.recorder import FlightRecorder, open_recorder_in
from companion.io.links import Link, LinkOpenError, open_link, parse_link_url
from companion.io.stream import StreamLink
from companion.link import events as ev
from companion.link.codec import signing_timestamp_10us
from companion.link.session import OffboardSession, SessionConfig
from companion.link.session_config import DEFAULT_STREAMS_US, FAST_STREAMS

TICK_S = 0.01  # session timers run at least this often (wall time), s
MAX_BATCH = 64  # datagrams decoded together when a backlog is found
STALE_MS = 50  # state samples this much older than the newest in a backlog are skipped, ms
REBOOT_WATCH_S = 0.5  # after an unplanned end, listen this long (wall) for a rebooted autopilot, s
SET_ATTITUDE_TARGET_ID = 82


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


def wall_signing_clock() -> int:
    """MAVLink 2 signing clock from the wall clock: 10 us units since 2015-01-01 UTC."""
    return signing_timestamp_10us(time.time())


async def fly(
    link: Link,
    session: OffboardSession,
    core: FlightCore,
    recorder: FlightRecorder,
    stop: asyncio.Event,
    *,
    connect_timeout_s: float,
    state_timeout_s: float = 10.0,
    reference_link: Link | None = None,
    say: Callable[[str], None] = lambda text: None,
    hard_timeout_s: float | None = None,
    signing_clock: Callable[[], int] | None = None,
) -> RunStats:
    """Run the flight until the core finishes; raise NoAutopilotError on no autopilot.

    ``stop`` (set by Ctrl-C / SIGTERM) is handed to the core once as a StopRequest: it lands.
    ``hard_timeout_s`` (wall) is a last resort for a silent autopilot after take-off.
    ``signing_clock`` (when the session's codec signs): the MAVLink 2 signing timestamp now
    (10 us units, see :func:`wall_signing_clock`); it moves the codec's signing clock forward
    before every batch of sends (the codec reads no clock).
    """
    loop = asyncio.get_running_loop()
    stats = RunStats()
    t0 = loop.time()
    seq = 0
    stop_sent = False
    ap_clock = AutopilotClock()  # the autopilot's time between samples ([predictor] bridge_hz)
    last_tick_s: float | None = None
    # the autopilot link is read directly (one wake-up per datagram); a reference link, if any,
    # through a reader task into a deque that the loop drains (target reports are timestamped)
    ref_pending: deque[Any] = deque()
    pumps = [asyncio.create_task(_pump(reference_link, ref_pending))] \
        if reference_link is not None else []
    recorder.record_event("flight_start", **start_record(core.cfg, core.opt))
    # Everything alive now (modules, dialect tables, PROJ) lives for the whole flight: move it out
    # of the collector's sight, so a full collection in flight scans only what the flight made
    # (a full collection of it all took 12-46 ms here: 0.06-0.23 s of a 5x-speed mock).
    gc.collect()
    gc.freeze()

    def feed(event: Any, t_rx: float | None) -> None:
        """Feed one input; setpoints go out first, the sidecar records right after."""
        nonlocal seq
        records: list[tuple[str, dict[str, Any]]] = [("flight_input", encode_input(event))]
        for action in core.feed(event):
            _execute(action, seq, t_rx, records)
        for kind, fields in records:
            if kind == "step":
                recorder.record_step(fields["signals"], t_s=fields["t_s"])
            else:
                recorder.record_event(kind, seq=seq, **fields)
        seq += 1

    def _execute(action: Any, n: int, t_rx: float | None,
                 records: list[tuple[str, dict[str, Any]]]) -> None:
        now = loop.time()
        if isinstance(action, SetpointAction):
            if not session.send_attitude_target(action.omega_frd_rad_s, action.thrust_norm,
                                                action.cause, now):
                stats.setpoints_refused += 1
            flush(t_rx, action.cause if action.cause != "entry" else None)
            records.append(("flight_setpoint", {
                "t_s": action.t_s, "omega_frd_rad_s": action.omega_frd_rad_s,
                "thrust_norm": action.thrust_norm, "cause": action.cause}))
        elif isinstance(action, CommandAction):
            {"offboard": session.set_mode_offboard, "arm": session.arm,
             "land": session.set_mode_land, "hold": session.set_mode_hold}[action.name](now)
        elif isinstance(action, StepAction):
            records.append(("step", {"t_s": action.t_s, "signals": action.signals}))
        elif isinstance(action, NoteAction):
            records.append(("note", {"note": action.kind, "text": action.text}))
            say(action.text)
            if action.kind == "warning":
                stats.warnings.append(action.text)
        elif isinstance(action, FinishedAction):
            records.append(("finished", {"ok": action.ok, "reason": action.reason}))
            say(("done: " if action.ok else "ended: ") + action.reason)

    def flush(t_rx: float | None = None, cause: str | None = None) -> None:
        for out in session.datagrams_to_send():
            if link.send(out.data):
                if out.msgid == SET_ATTITUDE_TARGET_ID:
                    if t_rx is not None and cause is not None:
                        stats.latency_by_cause_us.setdefault(cause, []).append(
                            (time.perf_counter() - t_rx) * 1e6)
                    stats.setpoint_bytes += len(out.data)
                    stats.setpoints_transmitted += 1
                recorder.record_frame(out.data, "tx", cause=out.cause)
                stats.bytes_sent += len(out.data)

    try:
        while core.phase != "done":
            if signing_clock is not None:
                session.codec.advance_signing_clock(signing_clock())
            data = link.recv_nowait()
            is_ref = False
            if data is None and ref_pending:
                data, is_ref = ref_pending.popleft(), True
            if data is None:
                try:
                    data = await asyncio.wait_for(link.recv(), TICK_S)
                except TimeoutError:
                    data = None
                except ConnectionError as exc:  # a stream ended (device gone, server closed)
                    raise NoAutopilotError(f"link {link.url} closed ({exc})") from None
            t_rx = time.perf_counter()  # the datagram leaves the endpoint's queue
            now = loop.time()
            batch = [data] if data is not None else []
            if data is not None and not is_ref:  # a backlog (after a stall): decode it all,
                while len(batch) < MAX_BATCH and (more := link.recv_nowait()) is not None:
                    batch.append(more)  # then control on its newest state only
            for dgram in batch:
                result = session.receive_datagram(dgram.data, now)
                stats.frames_received += len(result.frames)
                for frame in result.frames:
                    recorder.record_frame(frame.frame, "rx")
                if result.from_autopilot and not is_ref:
                    link.set_peer(dgram.addr)
            session.tick(now)
            events = session.events()
            stale = _stale_samples(events)
            stats.state_samples_skipped += len(stale)
            for i, event in enumerate(events):
                if i in stale:
                    continue
                if isinstance(event, ev.LocalPosition):
                    ap_clock.observe(event.time_boot_ms / 1000.0, now)
                if isinstance(event, ev.AutopilotRebooted):
                    stats.autopilot_rebooted = True
                if is_flight_input(event):
                    feed(event, t_rx if data is not None and not is_ref else None)
                elif isinstance(event, ev.LinkWarning):
                    if event.kind == "heartbeat_gap":
                        stats.heartbeat_gaps += event.count
                    recorder.record_event("link_warning", warning=event.kind, count=event.count)
            if core.bridge_hz > 0.0 and (t_ap := ap_clock.now(loop.time())) is not None and \
                    (last_tick_s is None or t_ap - last_tick_s >= 1.0 / core.bridge_hz):
                last_tick_s = t_ap  # between state samples: a step on the predictor's bridge
                feed(ClockTick(t_ap), None)
            if stop.is_set() and not stop_sent:
                stop_sent = True
                feed(StopRequest("interrupted"), None)
            flush()
            elapsed = loop.time() - t0
            if core.phase == "connect" and elapsed > connect_timeout_s:
                raise NoAutopilotError(f"no autopilot heartbeat on {link.url} within "
                                       f"{connect_timeout_s:g} s")
            if core.phase == "streams" and elapsed > connect_timeout_s + state_timeout_s:
                raise NoAutopilotError("autopilot heard, but no LOCAL_POSITION_NED / "
                                       f"ATTITUDE_QUATERNION within {state_timeout_s:g} s")
            if hard_timeout_s is not None and elapsed > hard_timeout_s:
                stats.warnings.append(f"wall-clock limit of {hard_timeout_s:g} s reached")
                say(f"ended: wall-clock limit of {hard_timeout_s:g} s reached")
                break
        if core.finished is not None and not core.finished.ok and not stats.autopilot_rebooted:
            await _watch_for_reboot(link, session, stats, say)
    finally:
        for task in pumps:
            task.cancel()
        flush()
        gc.unfreeze()
    return stats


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


# ==================================================================== companion run
def stop_on_signals(loop: asyncio.AbstractEventLoop) -> asyncio.Event:
    """An event set by SIGINT / SIGTERM (Ctrl-C lands the vehicle instead of killing the run)."""
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # pragma: no cover - not main thread
            pass
    return stop


def release_signals(loop: asyncio.AbstractEventLoop) -> None:
    """Undo :func:`stop_on_signals`."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.remove_signal_handler(sig)
        except (NotImplementedError, RuntimeError):  # pragma: no cover
            pass


class RunError(RuntimeError):
    """A one-line reason the run could not start or failed before take-off."""


@dataclass(frozen=True, slots=True)
class RunRequest:
    target_url: str
    cfg: Config
    options: FlightOptions
    log_dir: Path
    reference_url: str | None = None
    verbose: bool = True
    log_stem: str | None = None
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes: sign everything sent
    require_signed_telemetry: bool = False  # drop (and count) unsigned frames from the autopilot
    signing_link_id: int = 1  # MAVLink 2 signing link id of the autopilot link

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("the MAVLink signing key must be 32 bytes")
        if self.require_signed_telemetry and self.signing_key is None:
            raise ValueError("--require-signed-telemetry needs --signing-key")
        if not 0 <= self.signing_link_id <= 255:
            raise ValueError(f"signing link id must be in 0..255, got {self.signing_link_id}")


def session_config(cfg: Config) -> SessionConfig:
    """The session for this config: PX4 ids, the target's system id, streams, the rate limit."""
    lim = cfg.limits.rate_max_rad_s
    fast_us = round(1e6 / cfg.flight.state_stream_hz)
    streams = tuple((m, fast_us if m in FAST_STREAMS else us) for m, us in DEFAULT_STREAMS_US)
    return SessionConfig(target_sysid=cfg.flight.target_sysid,
                         streams_us=streams,  # + SessionConfig.streams_off switched off
                         max_rate_rad_s=lim if lim > 0 else ev.MAX_RATE_RAD_S)


async def _run_async(req: RunRequest) -> tuple[dict[str, Any], bool]:
    target = parse_link_url(req.target_url, "autopilot", "--target")  # ValueError: one line
    ref_url = (parse_link_url(req.reference_url, "reference", "--reference-link")
               if req.reference_url is not None else None)
    try:
        link = await open_link(target)
    except LinkOpenError as exc:
        raise RunError(str(exc)) from None
    ref_link = None
    try:
        if ref_url is not None:
            try:
                ref_link = await open_link(ref_url)
            except LinkOpenError as exc:
                raise RunError(f"reference link: {exc}") from None
        try:
            recorder = open_recorder_in(req.log_dir, req.log_stem)
        except OSError as exc:
            raise RunError(f"cannot write the flight log in {req.log_dir}: {exc}") from None
        core = FlightCore(req.cfg, req.options)
        session = OffboardSession(session_config(req.cfg))
        clock = None
        if req.signing_key is not None:
            clock = wall_signing_clock
            session.codec.enable_signing(req.signing_key, link_id=req.signing_link_id,
                                         timestamp_10us=clock(),
                                         require_signed=req.require_signed_telemetry)
        loop = asyncio.get_running_loop()
        stop = stop_on_signals(loop)

        def say(text: str) -> None:
            if req.verbose:
                print(f"companion: {text}", file=sys.stderr, flush=True)

        fl = req.cfg.flight
        hard = fl.connect_timeout_s + 10.0 + 10 * (req.options.duration_s + req.options.approach_timeout_s + fl.land_timeout_s)
        try:
            stats = await fly(link, session, core, recorder, stop,
                              connect_timeout_s=fl.connect_timeout_s, reference_link=ref_link,
                              say=say, hard_timeout_s=hard, signing_clock=clock)
        except NoAutopilotError as exc:
            recorder.discard_if_nothing_heard()  # no empty log after a failed connect
            raise RunError(str(exc) + _signing_hint(session, req)) from None
        finally:
            recorder.close()
            release_signals(loop)
    finally:
        link.close()
        if ref_link is not None:
            ref_link.close()
    summary = _summary(core, stats, session, recorder.tlog_path, recorder.sidecar_path)
    if stats.autopilot_rebooted and "rebooted" not in str(summary.get("reason")):
        summary["reason"] = ("autopilot restarted (time_boot_ms started over; not re-arming or "
                             f"re-entering OFFBOARD): {summary.get('reason')}")
    summary["signing"] = req.signing_key is not None
    summary["rx_datagrams"] = link.rx_datagrams  # every datagram read from the autopilot link
    summary["rx_dropped"] = link.rx_dropped  # dropped by the endpoint's full queue (oldest first)
    summary["link"] = str(link.url)
    summary.update(link_stream_counters(link))
    summary["require_signed_telemetry"] = req.require_signed_telemetry
    ok = core.finished is not None and core.finished.ok
    return summary, ok


def link_stream_counters(link: Link) -> dict[str, int]:
    """For a byte stream (TCP, serial): bytes read, bytes between frames, frames dropped at send."""
    if not isinstance(link, StreamLink):
        return {}
    return {"rx_bytes": link.rx_bytes, "stream_garbage_bytes": link.framer.garbage_bytes,
            "stream_garbage_runs": link.framer.garbage_runs, "tx_dropped": link.tx_dropped}


def _signing_hint(session: OffboardSession, req: RunRequest) -> str:
    """Why nothing was heard, when signing explains it (counts only; the key never appears)."""
    bad = session.codec.bad_counts
    hints = []
    if bad.get("bad_signature"):
        hints.append(f"{bad['bad_signature']} frames had a bad signature or an old timestamp "
                     "(is --signing-key the autopilot's key?)")
    if bad.get("unsigned"):
        hints.append(f"{bad['unsigned']} unsigned frames ignored (--require-signed-telemetry; "
                     "is signing enabled on the autopilot?)")
    return "; " + "; ".join(hints) if hints else ""


def _summary(core: FlightCore, stats: RunStats, session: OffboardSession,
             tlog: Path | None, sidecar: Path | None) -> dict[str, Any]:
    s = core.summary()
    every = [x for v in stats.latency_by_cause_us.values() for x in v]
    s.update({
        "setpoints_transmitted": stats.setpoints_transmitted,
        "setpoints_refused": stats.setpoints_refused,
        "bytes_sent": stats.bytes_sent,
        "setpoint_bytes": stats.setpoint_bytes,
        "frames_received": stats.frames_received,
        "state_samples_skipped": stats.state_samples_skipped,
        "latency_us": _percentiles(stats.latency_us),  # trigger-caused setpoints
        "latency_all_us": _percentiles(every),  # every controller-caused setpoint
        "link_counters": session.counters,
        "autopilot_rebooted": stats.autopilot_rebooted,
        "heartbeat_gaps": stats.heartbeat_gaps,
        "warnings": stats.warnings[-10:],
        "tlog": str(tlog) if tlog else None,
        "sidecar": str(sidecar) if sidecar else None,
    })
    return s


def _percentiles(samples_us: list[float]) -> dict[str, float | int | None]:
    lat = sorted(samples_us)
    if not lat:
        return {"median": None, "p99": None, "max": None, "n": 0}
    return {"median": statistics.median(lat), "p99": lat[min(len(lat) - 1, int(0.99 * len(lat)))],
            "max": lat[-1], "n": len(lat)}


def run_flight(req: RunRequest) -> tuple[dict[str, Any], bool]:
    """Fly one flight; returns (summary, ok). Raises RunError / ValueError with one line."""
    return asyncio.run(_run_async(req))
