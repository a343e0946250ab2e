"""The asyncio edge: two UDP links as PX4 SITL opens them, and the real-time (or N x) clock.

The onboard link may instead be a byte stream (``RunOptions.serial`` / ``tcp_port``): a serial
device or pseudo-terminal, or a TCP server (sitl_mock/stream.py), as a vehicle's TELEM2 port is.

Only this module touches sockets and the wall clock.  Simulated time is
``(loop.time() - start) * speed``; every tick the autopilot and the target are advanced to it and
their datagrams are sent.

Lockstep (``--lockstep``): the wall clock is not used at all; simulated time advances only when
the onboard client sends SYSTEM_TIME with a later ``time_boot_ms`` ("advance to this time"), so
the client owns the clock, as a simulator does in PX4's lockstep.  Messages are handled at the
simulated time at which they arrive, in order, so a client that sends the same sequence gets the
same flight (and the same ground-truth file) every time.

A datagram is handed to the autopilot at once (after advancing it to "now"), and its replies
(COMMAND_ACK, PING, PARAM_VALUE...) leave in the same callback.

Destinations of a link (:class:`Peers`): the configured remote address from the start (the mock
speaks first, as PX4 does, so a client that only listens -- MAVSDK's ``udpin://`` -- finds it),
plus every address that has sent a *good* MAVLink 2 frame to that link.  Garbage never adds or
redirects a destination.

Signing (``RunOptions.signing_key``): every frame the mock sends (autopilot and target) is signed,
and every frame it receives must be signed with the same key and fresh (``sitl_mock.signing``);
refused frames are counted and never redirect a link.  The signing clock is the wall clock (UTC),
whatever the simulation speed, as the MAVLink signing timestamp is defined; this module is the one
place that reads it.
"""

from __future__ import annotations

import asyncio
import errno
import json
import logging
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from sitl_mock.autopilot import GCS, ONBOARD, Autopilot
from sitl_mock.config import MockConfig
from sitl_mock.signing import Verifier, timestamp_10us
from sitl_mock.stream import SerialStream, StreamError, TcpStream
from sitl_mock.target import TargetSystem
from sitl_mock.truth import TruthWriter

log = logging.getLogger("sitl_mock")
LINK_NAMES = ("onboard", "gcs")
MAX_CATCH_UP_S = 0.02  # simulated seconds the clock may advance in one step (see sim_now)
BAD_INPUT_LOG_PERIOD_S = 1.0  # wall seconds: bad input is logged at most once per kind per second
BAD_KINDS = ("bad_crc", "mavlink1", "unknown_id", "truncated", "garbage", "undecodable",
             "invalid", "unsigned", "bad_signature", "replayed")


class MockError(Exception):
    """A start-up problem the user can fix (busy port, bad address); printed as one line."""


Address = tuple[str, int]


class Peers:
    """Where a link sends: the configured remote plus senders of good frames (at most ``cap``)."""

    def __init__(self, default: Address | None, cap: int = 8) -> None:
        self.default = default
        self.cap = cap
        self.learned: list[Address] = []

    def note_valid(self, addr: Address) -> None:
        addr = (addr[0], addr[1])
        if addr == self.default or addr in self.learned:
            return
        self.learned.append(addr)
        if len(self.learned) > self.cap:
            self.learned.pop(0)

    def destinations(self) -> list[Address]:
        return ([self.default] if self.default else []) + self.learned


@dataclass(frozen=True, slots=True)
class RunOptions:
    speed: float = 1.0  # simulated seconds per wall-clock second
    duration_s: float = 0.0  # stop after this much simulated time (0 = run until signalled)
    truth_path: str | None = None
    status_interval_s: float = 10.0  # wall seconds between status lines (0 = none)
    tick_s: float = 0.002  # loop period, s (simulated time: divided by the speed on the wall clock)
    lockstep: bool = False  # time advances only on the client's SYSTEM_TIME
    max_catch_up_s: float = MAX_CATCH_UP_S  # see MockServer.sim_now; 0 = follow the wall clock
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes: signing required
    serial: str | None = None  # onboard link on this serial device ("pty": a new pty pair)
    tcp_port: int | None = None  # onboard link served on this TCP port (0: a free one)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, server: MockServer, link: int) -> None:
        self.server = server
        self.link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.server.on_datagram(self.link, data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP unreachable etc.: not fatal
        self.server.send_errors += 1


RECEIVE_BUFFER_BYTES = 1 << 20  # asked of the kernel (capped by net.core.rmem_max)


def _enlarge_receive_buffer(transport: asyncio.BaseTransport) -> None:
    """A bigger socket receive buffer: a burst of datagrams is queued, not dropped (best effort)."""
    sock = transport.get_extra_info("socket")
    if sock is None:
        return
    try:
        if sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < RECEIVE_BUFFER_BYTES:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError:
        pass


class MockServer:
    """Owns the transports, the autopilot, the target and the clock of one mock process."""

    def __init__(self, cfg: MockConfig, opts: RunOptions) -> None:
        self.cfg = cfg
        self.opts = opts
        self.ap = Autopilot(cfg)
        self.target = TargetSystem(cfg.target, cfg.home, np.random.default_rng(cfg.target.seed))
        link = cfg.link
        self.peers = [Peers((link.onboard_remote_address, link.onboard_remote_port)),
                      Peers((link.gcs_remote_address, link.gcs_remote_port))]
        self.transports: list[asyncio.DatagramTransport | None] = []
        self.bound: list[Address | None] = []
        # the onboard link on a byte stream instead of UDP (sitl_mock/stream.py)
        self.stream: SerialStream | TcpStream | None = None
        if opts.serial is not None:
            self.stream = SerialStream(opts.serial, self._on_stream_packet)
        elif opts.tcp_port is not None:
            self.stream = TcpStream(link.bind_address, opts.tcp_port, self._on_stream_packet)
        self.send_errors = 0
        self.rx_datagrams = [0, 0]  # datagrams received per link, whatever they held
        self._bad_logged: list[dict[str, int]] = [{}, {}]  # counters at the last bad-input log
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wall0 = 0.0
        self._wall_last = 0.0
        self._sim_t = 0.0
        self.clock_slips = 0  # host stalls that slowed the simulation down
        self.clock_slip_s = 0.0  # simulated seconds not simulated because of them
        self._stopping = False

    async def open(self) -> None:
        """Bind both links; a busy port or bad address is a MockError naming it."""
        loop = asyncio.get_running_loop()
        self._loop = loop
        link = self.cfg.link
        for peers in self.peers:  # resolve names once, so a learned sender equals the default
            if peers.default:
                try:
                    host = socket.gethostbyname(peers.default[0])
                except OSError:
                    raise MockError(f"cannot resolve remote address {peers.default[0]!r}") from None
                peers.default = (host, peers.default[1])
        for k, port in ((ONBOARD, link.onboard_local_port), (GCS, link.gcs_local_port)):
            if k == ONBOARD and self.stream is not None:  # the onboard link is the stream
                self.transports.append(None)
                self.bound.append(None)
                continue

            def factory(k: int = k) -> _Protocol:
                return _Protocol(self, k)

            try:
                transport, _ = await loop.create_datagram_endpoint(
                    factory, local_addr=(link.bind_address, port))
            except OSError as exc:
                self.close()
                what = "is already in use" if exc.errno == errno.EADDRINUSE else (
                    f"cannot be bound ({exc.strerror or exc})")
                raise MockError(f"UDP port {port} on {link.bind_address} ({LINK_NAMES[k]} "
                                f"link) {what}") from None
            self.transports.append(transport)  # type: ignore[arg-type]
            _enlarge_receive_buffer(transport)
            self.bound.append(transport.get_extra_info("sockname")[:2])
        try:
            if isinstance(self.stream, SerialStream):
                self.stream.open(loop)
            elif isinstance(self.stream, TcpStream):
                await self.stream.open(loop)
        except StreamError as exc:
            self.close()
            raise MockError(str(exc)) from None
        self._wall0 = loop.time()
        self._wall_last = self._wall0
        if self.opts.signing_key is not None:
            self._enable_signing(self.opts.signing_key, timestamp_10us(time.time()))

    def _enable_signing(self, key: bytes, now_10us: int) -> None:
        for k, link in enumerate(self.ap.links):
            link.encoder.enable_signing(key, link_id=k, timestamp_10us=now_10us)
            link.decoder.verifier = Verifier(key, now_10us)
        self.target.encoder.enable_signing(key, link_id=0, timestamp_10us=now_10us)

    def _advance_signing_clock(self) -> None:
        if self.opts.signing_key is None:
            return
        now = timestamp_10us(time.time())
        for link in self.ap.links:
            verifier = link.decoder.verifier
            if verifier is not None:
                verifier.advance_clock(now)
                now_link = verifier.now_10us  # never sign older than what was received
            else:
                now_link = now
            link.encoder.advance_signing_clock(now_link)
        self.target.encoder.advance_signing_clock(now)

    def close(self) -> None:
        for t in self.transports:
            if t is not None:
                t.close()
        self.transports = []
        if self.stream is not None:
            self.stream.close()

    def sim_now(self) -> float:
        """Simulated time: the wall clock times ``speed``, except that one step of it never
        exceeds ``MAX_CATCH_UP_S``.  A host stall (a descheduled VM, a GC pause) then slows the
        simulation down, as PX4's lockstep does, instead of flying the vehicle blind on its held
        setpoint for speed x stall seconds while the companion is stalled too.
        ``max_catch_up_s = 0`` keeps the pure wall clock (for measuring the reachable speed)."""
        assert self._loop is not None
        if self.opts.lockstep:
            return self.ap.t_s
        wall = self._loop.time()
        step = (wall - self._wall_last) * self.opts.speed
        self._wall_last = wall
        cap = self.opts.max_catch_up_s
        if cap > 0.0 and step > cap:
            self.clock_slip_s += step - cap
            self.clock_slips += 1
            step = cap
        if step > 0.0:
            self._sim_t += step
        return self._sim_t

    def stop(self) -> None:
        self._stopping = True

    def on_datagram(self, link: int, data: bytes, addr: Any) -> None:
        self.rx_datagrams[link] += 1
        self.ap.advance(self.sim_now())
        if self.ap.receive(link, data) > 0 and addr is not None:
            self.peers[link].note_valid(addr)
        if self.ap.clock_requests:
            t_s = max(self.ap.clock_requests)
            self.ap.clock_requests.clear()
            if self.opts.lockstep:
                self.flush()  # replies to what came before the time step
                self.ap.advance(t_s)
                self._send_target(self.target.advance(self.ap.t_s))
        self.flush()

    def _on_stream_packet(self, packet: bytes) -> None:
        """A frame (or a run of garbage) from the onboard byte stream: as a datagram."""
        self.on_datagram(ONBOARD, packet, None)

    def _send(self, link: int, data: bytes) -> None:
        if link == ONBOARD and self.stream is not None:
            self.stream.write(data)
            return
        transport = self.transports[link]
        if transport is not None:
            for dest in self.peers[link].destinations():
                transport.sendto(data, dest)

    def flush(self) -> None:
        if not self.transports:
            return
        for link, data in self.ap.data_to_send():
            self._send(link, data)

    def _send_target(self, datagrams: list[bytes]) -> None:
        if not self.transports:
            return
        for data in datagrams:
            for link in (ONBOARD, GCS):
                self._send(link, data)

    def log_bad_input(self) -> list[str]:
        """One log line per link and kind of bad input that grew since the last call."""
        lines = []
        for k, link in enumerate(self.ap.links):
            now = link.counters.as_dict()
            last = self._bad_logged[k]
            for kind in BAD_KINDS:
                delta = now[kind] - last.get(kind, 0)
                if delta > 0:
                    lines.append(f"{LINK_NAMES[k]} link: {delta} {kind} in the last "
                                 f"{BAD_INPUT_LOG_PERIOD_S:.0f} s (total {now[kind]})")
            self._bad_logged[k] = now
        for line in lines:
            log.warning(line)
        return lines

    def status_line(self) -> str:
        c = self.ap.counters()
        bad = {k: v for k, v in c.items() if k != "ok" and v}
        return (f"sitl-mock t={self.ap.t_s:.1f}s mode={self.ap.mode.name} armed={self.ap.armed} "
                f"z={self.ap.vehicle.plant.p_ned_m[2]:.2f}m rx_ok={c['ok']} bad={bad}")

    async def run(self, truth_fh: IO[str] | None = None) -> dict[str, int]:
        """Run until stopped or ``duration_s`` of simulated time; return the counters."""
        assert self._loop is not None
        truth = TruthWriter(truth_fh, self.cfg, self.cfg.target.enabled) if truth_fh else None
        next_status = self._loop.time() + self.opts.status_interval_s
        next_bad_log = self._loop.time() + BAD_INPUT_LOG_PERIOD_S
        n_events = 0
        try:
            while not self._stopping:
                t = self.sim_now()
                if self.opts.duration_s > 0.0:
                    t = min(t, self.opts.duration_s)
                self._advance_signing_clock()
                self.ap.advance(t)
                self.flush()
                self._send_target(self.target.advance(self.ap.t_s))
                if truth:
                    truth.write_states(self.ap.truth_to_write())
                else:
                    self.ap.truth_to_write()
                for line in self.ap.events[n_events:]:
                    log.info(line)
                n_events = len(self.ap.events)
                if self._loop.time() >= next_bad_log:
                    self.log_bad_input()
                    next_bad_log = self._loop.time() + BAD_INPUT_LOG_PERIOD_S
                if self.opts.status_interval_s > 0 and self._loop.time() >= next_status:
                    log.info(self.status_line())
                    next_status += self.opts.status_interval_s
                if self.opts.duration_s > 0.0 and self.ap.t_s >= self.opts.duration_s - 1e-6:
                    break
                # tick_s of *simulated* time per iteration at any speed: faster than real time,
                # a wall-clock tick would batch telemetry and delay setpoints by tick_s * speed
                await asyncio.sleep(self.opts.tick_s / max(1.0, self.opts.speed))
        finally:
            counters = self.ap.counters()
            counters["send_errors"] = self.send_errors
            counters["clock_slips"] = self.clock_slips
            counters["clock_slip_s"] = round(self.clock_slip_s, 6)
            counters["onboard_datagrams"] = self.rx_datagrams[ONBOARD]
            counters["gcs_datagrams"] = self.rx_datagrams[GCS]
            if self.stream is not None:  # packets of the stream are in onboard_datagrams
                counters["stream_tx_dropped"] = self.stream.tx_dropped
            if truth:
                truth.write_states(self.ap.truth_to_write())
                truth.close(self.ap.t_s, counters)
            self.close()
        return counters


async def serve(cfg: MockConfig, opts: RunOptions, ready_out: IO[str] = sys.stdout) -> dict:
    """Open, announce the bound ports on one JSON line, run, return the counters."""
    server = MockServer(cfg, opts)
    await server.open()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, server.stop)
        except (NotImplementedError, RuntimeError):
            pass
    onboard = server.bound[ONBOARD]
    ready = {
        "onboard_local": list(onboard) if onboard else None,
        "gcs_local": list(server.bound[GCS] or ()),
        "onboard_remote": list(server.peers[ONBOARD].default or ()),
        "gcs_remote": list(server.peers[GCS].default or ()), "speed": opts.speed,
        "target_system_id": cfg.target.system_id if cfg.target.enabled else None,
        "signing": opts.signing_key is not None,
    }
    if isinstance(server.stream, SerialStream):
        ready["onboard_serial"] = server.stream.path  # e.g. /dev/pts/3: the client opens this
    elif isinstance(server.stream, TcpStream):
        ready["onboard_tcp"] = list(server.stream.bound or ())
    print("sitl-mock ready " + json.dumps(ready), file=ready_out, flush=True)
    truth_fh = open(opts.truth_path, "w", encoding="utf-8") if opts.truth_path else None
    try:
        counters = await server.run(truth_fh)
    finally:
        if truth_fh:
            truth_fh.close()
    log.info(server.status_line())
    return counters
