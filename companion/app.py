"""The asyncio edge of ``companion run``: open the link(s) (UDP, TCP or serial:
companion/io/links.py), build the parts, fly, summarise.

Everything is passed in (links, session, core, recorder, stop event), so tests and the demo wire
their own.  The flight loop itself (datagrams <-> session <-> flight core -> recorder) is
:class:`companion.flightloop.FlightLoop` (``fly`` is re-exported here).

:func:`run_flight` is ``companion run`` as a function (open links, build the parts, fly,
summarise); ``companion demo`` calls the same function.  Failures the user can cause (bad URL,
busy port, no autopilot) are :class:`RunError` / ValueError with a one-line message.

Faults the edge handles (issue 7): with ``RunRequest.signing_key`` every frame sent is MAVLink 2
signed (the codec's signing clock is moved from the wall clock before each batch, 10 us units) and
with ``require_signed_telemetry`` unsigned frames are dropped and counted by the codec; a heartbeat
timeout while the autopilot's state stream still flows is a lossy link, not a lost autopilot (the
session decides so and warns ``heartbeat_gap``, summed here as ``heartbeat_gaps``); after an
unplanned end the edge listens a moment longer (sending nothing) to tell a restarted autopilot
(time_boot_ms started over) apart."""

from __future__ import annotations

import asyncio
import signal
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.config import Config
from companion.flight import FlightCore, FlightOptions
from companion.flightlog.recorder import open_recorder_in
from companion.flightloop import (  # noqa: F401 - _stale_samples: re-exported for tests
    NoAutopilotError,
    RunStats,
    _stale_samples,
    fly,
)
from companion.io.links import Link, LinkOpenError, open_link, parse_link_url
from companion.io.stream import StreamLink
from companion.link import events as ev
from companion.link.codec import signing_timestamp_10us
from companion.link.downlink import (
    DownlinkPlan,
    LinkBudgetError,
    plan_downlink,
    reserved_setpoints_hz,
)
from companion.link.session import OffboardSession, SessionConfig
from companion.link.session_config import DEFAULT_STREAMS_US, FAST_STREAMS
from companion.status import StatusLine

__all__ = ["NoAutopilotError", "RunError", "RunRequest", "RunStats", "fly", "run_flight",
           "session_config", "stop_on_signals", "release_signals", "wall_signing_clock"]


def wall_signing_clock() -> int:
    """MAVLink 2 signing clock from the wall clock: 10 us units since 2015-01-01 UTC."""
    return signing_timestamp_10us(time.time())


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


MIN_BRIDGED_STATE_HZ = 10.0  # state rate floor of a downlink plan when the predictor bridges, Hz


def downlink_plan(cfg: Config, signed: bool = False) -> DownlinkPlan | None:
    """The streams that fit ``[link]`` (companion/link/downlink.py); None without a capacity.

    Raises LinkBudgetError (a ValueError, one line) when the flight cannot fit at all."""
    lk = cfg.link
    if not lk.plans_downlink:
        return None
    tr = cfg.trigger
    bridged = cfg.predictor.kind != "none" and cfg.predictor.bridge_hz > 0.0
    # the slowest state the controller can use: one sample per dt_max_s, or, bridged by the
    # predictor between samples, MIN_BRIDGED_STATE_HZ (in process: 10 Hz tracked at 0.03 m, 5 Hz
    # diverged: a plan below it would be one the controller cannot fly)
    min_state_hz = MIN_BRIDGED_STATE_HZ if bridged else 1.0 / cfg.flight.dt_max_s
    return plan_downlink(lk.capacity_bytes_s, lk.max_share, cfg.flight.state_stream_hz,
                         min_state_hz,
                         reserved_setpoints_hz(tr.transmit, tr.periodic_hz, lk.uplink_setpoints_hz),
                         lk.timesync_period_s, lk.other_downlink_bytes_s, signed, lk.echo_hz)


def session_config(cfg: Config, plan: DownlinkPlan | None = None) -> SessionConfig:
    """The session for this config: PX4 ids, the target's system id, streams, the rate limit."""
    lim = cfg.limits.rate_max_rad_s
    fast_us = round(1e6 / cfg.flight.state_stream_hz)
    streams = tuple((m, fast_us if m in FAST_STREAMS else us) for m, us in DEFAULT_STREAMS_US)
    extra: dict[str, Any] = {}
    if plan is not None:  # only what the flight reads, at rates that fit the link
        extra = {"streams_us": plan.streams_us, "streams_off": plan.streams_off}
    return SessionConfig(**{"target_sysid": cfg.flight.target_sysid,
                            "streams_us": streams,  # + SessionConfig.streams_off switched off
                            "max_rate_rad_s": lim if lim > 0 else ev.MAX_RATE_RAD_S,
                            "timesync_period_s": cfg.link.timesync_period_s, **extra})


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
        try:
            plan = downlink_plan(req.cfg, signed=req.signing_key is not None)
        except LinkBudgetError as exc:
            raise RunError(f"{req.cfg.source}: {exc}") from None
        session = OffboardSession(session_config(req.cfg, plan))
        clock = None
        if req.signing_key is not None:
            clock = wall_signing_clock
            session.codec.enable_signing(req.signing_key, link_id=req.signing_link_id,
                                         timestamp_10us=clock(),
                                         require_signed=req.require_signed_telemetry)
        loop = asyncio.get_running_loop()
        stop = stop_on_signals(loop)

        status = StatusLine(sys.stderr) if req.verbose else None  # the live line, notes

        fl = req.cfg.flight
        hard = fl.connect_timeout_s + 10.0 + 10 * (req.options.duration_s + fl.target_timeout_s
                                                   + req.options.approach_timeout_s
                                                   + fl.land_timeout_s)
        try:
            stats = await fly(link, session, core, recorder, stop,
                              connect_timeout_s=fl.connect_timeout_s, reference_link=ref_link,
                              say=status.note if status else _silent, hard_timeout_s=hard,
                              signing_clock=clock, on_tick=status.tick if status else None)
        except NoAutopilotError as exc:
            recorder.discard_if_nothing_heard()  # no empty log after a failed connect
            raise RunError(str(exc) + _signing_hint(session, req)) from None
        finally:
            if status is not None:
                status.close()
            recorder.close()
            release_signals(loop)
    finally:
        link.close()
        if ref_link is not None:
            ref_link.close()
    if core.refused is not None:  # no --config and not the mock: a one-line error
        raise RunError(core.refused)
    summary = _summary(core, stats, session, recorder.tlog_path, recorder.sidecar_path)
    if stats.autopilot_rebooted and "rebooted" not in str(summary.get("reason")):
        summary["reason"] = ("autopilot restarted (time_boot_ms started over; not re-arming or "
                             f"re-entering OFFBOARD): {summary.get('reason')}")
    summary.update(link_figures(stats, req.cfg.link.capacity_bytes_s))
    summary["downlink_plan"] = plan.as_dict() if plan is not None else None
    summary["signing"] = req.signing_key is not None
    summary["rx_datagrams"] = link.rx_datagrams  # every datagram read from the autopilot link
    summary["rx_dropped"] = link.rx_dropped  # dropped by the endpoint's full queue (oldest first)
    summary["link"] = str(link.url)
    summary.update(link_stream_counters(link))
    summary["require_signed_telemetry"] = req.require_signed_telemetry
    ok = core.finished is not None and core.finished.ok
    return summary, ok


def link_figures(stats: RunStats, capacity_bytes_s: float) -> dict[str, Any]:
    """Bytes per second each way over the same wall-clock span, and their share of the link."""
    span = stats.wall_s
    up = stats.bytes_sent / span if span > 0 else None
    down = stats.bytes_received / span if span > 0 else None
    share = (up + down) / capacity_bytes_s \
        if up is not None and down is not None and capacity_bytes_s > 0 else None
    return {"uplink_bytes_per_s": up, "downlink_bytes_per_s": down, "link_share": share,
            "link_capacity_bytes_s": capacity_bytes_s or None, "link_wall_s": span}


def link_stream_counters(link: Link) -> dict[str, int]:
    """For a byte stream (TCP, serial): bytes read, bytes between frames, frames dropped at send."""
    if not isinstance(link, StreamLink):
        return {}
    return {"rx_bytes": link.rx_bytes, "stream_garbage_bytes": link.framer.garbage_bytes,
            "stream_garbage_runs": link.framer.garbage_runs, "tx_dropped": link.tx_dropped}


def _silent(text: str) -> None:
    """``say`` of a --quiet run."""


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
        **session.timesync.summary(),  # link_delay_ms, rtt_ms, clock_offset_s (link/timesync.py)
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
