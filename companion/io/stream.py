"""Asyncio byte-stream edge: a TCP client or a serial port, shown to the app as a UDP link is.

The flight loop (companion/app.py) reads *packets* and writes frames; over UDP a packet is a
datagram.  Here the bytes read go through a :class:`~companion.link.framing.StreamFramer`, so a
packet is one whole frame or one run of garbage between frames, and the session decodes it as it
decodes a datagram.  Frames sent are written whole, in order; when the device or the socket cannot
take them fast enough (a slow radio), at most ``max_tx_pending`` bytes wait and a frame beyond that
is dropped whole and counted (``tx_dropped``): never half a frame, never an unbounded backlog of
stale setpoints.

On a serial port the bound is line time, not bytes: at most ``MAX_TX_QUEUE_S`` of it may wait
(what the kernel's output queue holds, read with TIOCOUTQ, plus ours), so a 57600-baud radio
queues 576 bytes, not seconds of setpoints that would all arrive stale.  (A pseudo-terminal
reports no output queue: there its ~20 KB kernel buffer comes on top.)

The peer is fixed (the device, the server); :meth:`StreamLink.set_peer` does nothing.  When the
stream ends (the server closed, the device went away) the link closes and ``recv`` raises
ConnectionError once the queue is drained; ``close_reason`` says why.

Serial ports are opened with pyserial (``exclusive``: a second program on the same port is refused;
baud rate and raw 8N1 set by it) and then read and written on the event loop without threads
(non-blocking file descriptor, ``add_reader`` / ``add_writer``), as pyserial-asyncio does on POSIX.
"""

from __future__ import annotations

import asyncio
import errno
import fcntl
import os
import sys
import termios
from collections import deque
from collections.abc import Callable
from typing import Any

from companion.io.udp import Address, Datagram
from companion.io.url import LinkOpenError, LinkUrl
from companion.link.framing import StreamFramer

TCP_CONNECT_TIMEOUT_S = 5.0  # wall seconds to wait for the TCP server to accept, s
READ_CHUNK_BYTES = 4096  # bytes read from a serial port per wake-up
MAX_TX_PENDING_BYTES = 16384  # TCP: bytes that may wait to be written before frames are dropped
MAX_TX_QUEUE_S = 0.1  # serial: line time that may wait to be sent (kernel queue + ours), s
MIN_TX_QUEUE_BYTES = 512  # serial: whatever the baud rate, two setpoints and a command may wait


class StreamLink:
    """A byte stream with a framer, a bounded packet queue and UdpLink's counters and methods."""

    def __init__(self, url: LinkUrl, queue_size: int = 4096,
                 max_tx_pending: int = MAX_TX_PENDING_BYTES) -> None:
        self.url = url
        self.framer = StreamFramer()
        self._addr: Address = (url.device, url.baud) if url.kind == "serial" else (url.host, url.port)
        self._queue: deque[Datagram] = deque()
        self._queue_size = queue_size
        self._max_tx_pending = max_tx_pending
        self._ready = asyncio.Event()
        self._closed = False
        self._write: Callable[[bytes], int] | None = None  # returns bytes now waiting to be written
        self._shutdown: Callable[[], None] = lambda: None
        self.close_reason: str | None = None
        self.rx_datagrams = 0  # packets (frames and garbage runs) handed to the reader
        self.rx_bytes = 0
        self.rx_dropped = 0
        self.tx_datagrams = 0
        self.tx_bytes = 0
        self.tx_errors = 0
        self.tx_dropped = 0  # frames dropped whole: too much was still waiting to be written
        self.tx_pending = 0  # bytes waiting to be written after the last send

    # -- wiring (used by the openers)
    def _attach(self, write: Callable[[bytes], int], shutdown: Callable[[], None]) -> None:
        self._write = write
        self._shutdown = shutdown

    def _on_bytes(self, data: bytes) -> None:
        self.rx_bytes += len(data)
        for packet in self.framer.feed(data):
            self.rx_datagrams += 1
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self.rx_dropped += 1
            self._queue.append(Datagram(packet, self._addr))
        self._ready.set()

    def _on_closed(self, reason: str) -> None:
        if not self._closed:
            self.close_reason = reason
            for packet in self.framer.flush():  # a cut-off frame: the codec counts it
                self._queue.append(Datagram(packet, self._addr))
        self._closed = True
        self._ready.set()

    # -- the UdpLink interface
    @property
    def peer(self) -> Address:
        return self._addr

    def set_peer(self, addr: Address) -> None:
        """A stream has one peer: nothing to adopt."""

    @property
    def closed(self) -> bool:
        return self._closed

    def recv_nowait(self) -> Datagram | None:
        return self._queue.popleft() if self._queue else None

    async def recv(self) -> Datagram:
        """Wait for the next packet; raise ConnectionError once closed and drained."""
        while not self._queue:
            if self._closed:
                raise ConnectionError(self.close_reason or "closed")
            self._ready.clear()
            await self._ready.wait()
        return self._queue.popleft()

    def send(self, data: bytes) -> bool:
        """Write one frame whole; False (counted) if closed, failed or too much is waiting."""
        if self._write is None or self._closed:
            self.tx_errors += 1
            return False
        if self.tx_pending + len(data) > self._max_tx_pending:
            self.tx_dropped += 1
            return False
        try:
            self.tx_pending = self._write(data)
        except OSError as exc:
            self.tx_errors += 1
            self._on_closed(f"write failed: {exc.strerror or exc}")
            return False
        self.tx_datagrams += 1
        self.tx_bytes += len(data)
        return True

    def close(self) -> None:
        if not self._closed:
            self._on_closed("closed")
        self._shutdown()
        self._shutdown = lambda: None

    async def __aenter__(self) -> StreamLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------ TCP client
class _TcpProtocol(asyncio.Protocol):
    def __init__(self, link: StreamLink) -> None:
        self._link = link

    def data_received(self, data: bytes) -> None:
        self._link._on_bytes(data)

    def eof_received(self) -> bool:
        self._link._on_closed("the server closed the connection")
        return False

    def connection_lost(self, exc: Exception | None) -> None:
        self._link._on_closed(f"connection lost: {exc}" if exc else "connection closed")


async def open_tcp(url: LinkUrl, *, queue_size: int = 4096,
                   connect_timeout_s: float = TCP_CONNECT_TIMEOUT_S) -> StreamLink:
    """Connect to ``tcp://HOST:PORT``; LinkOpenError (one line) if it cannot."""
    loop = asyncio.get_running_loop()
    link = StreamLink(url, queue_size)
    try:
        transport, _ = await asyncio.wait_for(
            loop.create_connection(lambda: _TcpProtocol(link), url.host, url.port),
            connect_timeout_s)
    except TimeoutError:
        raise LinkOpenError(f"cannot connect to {url}: no answer within "
                            f"{connect_timeout_s:g} s") from None
    except OSError as exc:
        hint = (" (is mavlink-router or the simulator serving TCP there?)"
                if exc.errno == errno.ECONNREFUSED else "")
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        raise LinkOpenError(f"cannot connect to {url}: {reason}{hint}") from None

    def write(data: bytes) -> int:
        transport.write(data)
        return int(transport.get_write_buffer_size())

    link._attach(write, transport.close)
    return link


# ------------------------------------------------------------------ serial port
_SERIAL_HINTS = {
    errno.ENOENT: " (is the device plugged in? ls /dev/ttyACM* /dev/ttyUSB*)",
    errno.EACCES: " (add the user to the dialout group, then log in again)",
    errno.EBUSY: " (another program has it open)",
    errno.EAGAIN: " (another program has it open and locked)",
}


def open_serial_port(url: LinkUrl) -> Any:
    import serial  # pyserial

    try:
        return serial.Serial(url.device, url.baud, timeout=0, write_timeout=0, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        code = getattr(exc, "errno", None)
        reason = os.strerror(code) if isinstance(code, int) else str(exc).splitlines()[0]
        raise LinkOpenError(f"cannot open {url}: {reason}"
                            f"{_SERIAL_HINTS.get(code, '') if isinstance(code, int) else ''}"
                            ) from None


def serial_tx_limit_bytes(baud: int) -> int:
    """Bytes that may wait to be sent on a serial line: ``MAX_TX_QUEUE_S`` of line time (10 bits
    a byte, 8N1), at least ``MIN_TX_QUEUE_BYTES``."""
    return max(MIN_TX_QUEUE_BYTES, int(baud / 10 * MAX_TX_QUEUE_S))


def _kernel_out_queue(fd: int) -> int:
    """Bytes written but not yet sent by the driver (0 where the driver does not say)."""
    try:
        raw = fcntl.ioctl(fd, termios.TIOCOUTQ, b"\0\0\0\0")
    except OSError:
        return 0
    return max(0, int.from_bytes(raw, sys.byteorder, signed=True))


async def open_serial(url: LinkUrl, *, queue_size: int = 4096) -> StreamLink:
    """Open ``serial://DEVICE:BAUD`` (raw 8N1, exclusive); LinkOpenError (one line) if it cannot."""
    loop = asyncio.get_running_loop()
    port = open_serial_port(url)
    fd = port.fileno()
    os.set_blocking(fd, False)
    link = StreamLink(url, queue_size, max_tx_pending=serial_tx_limit_bytes(url.baud))
    pending = bytearray()

    def on_readable() -> None:
        try:
            data = os.read(fd, READ_CHUNK_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EIO: the device went away (or the pty's other end closed)
            shutdown()
            link._on_closed(f"read failed: {exc.strerror or exc}")
            return
        if not data:
            shutdown()
            link._on_closed("end of file")
            return
        link._on_bytes(data)

    def on_writable() -> None:
        try:
            n = os.write(fd, pending)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            link.tx_errors += 1
            shutdown()
            link._on_closed(f"write failed: {exc.strerror or exc}")
            return
        del pending[:n]
        link.tx_pending = len(pending) + _kernel_out_queue(fd)
        if not pending:
            loop.remove_writer(fd)

    def write(data: bytes) -> int:
        if pending:
            pending.extend(data)
        else:
            try:
                n = os.write(fd, data)
            except (BlockingIOError, InterruptedError):
                n = 0
            if n < len(data):
                pending.extend(data[n:])
                loop.add_writer(fd, on_writable)
        return len(pending) + _kernel_out_queue(fd)

    closed = False

    def shutdown() -> None:
        nonlocal closed
        if closed:
            return
        closed = True
        loop.remove_reader(fd)
        loop.remove_writer(fd)
        try:
            port.close()
        except OSError:
            pass

    loop.add_reader(fd, on_readable)
    link._attach(write, shutdown)
    return link
