"""The onboard link over a byte stream: a serial device (or a pseudo-terminal) or a TCP server.

PX4 talks to a companion computer over a serial port (TELEM2) more often than over UDP; with
``sitl-mock --serial pty`` the mock opens a pseudo-terminal pair, keeps the master end and
announces the other end's path (``/dev/pts/N``) in its ready line, so ``companion run --target
serial:///dev/pts/N:921600`` flies it exactly as it would fly a vehicle on a cable.  ``--serial
/dev/ttyUSB0:57600`` uses a real port (pyserial); ``--tcp PORT`` serves the link on TCP, as
mavlink-router or a SITL's TCP port does (every client hears everything; each has its framer).

A byte stream carries frames in pieces: :class:`Framer` holds back a frame until it is complete
and hands out packets the autopilot decodes as datagrams -- each valid frame alone, each run of
bytes between valid frames as one packet (counted there as garbage, bad CRC...).  Writes are
whole frames, non-blocking; what the port cannot take waits (at most ``MAX_PENDING_BYTES``), a
frame beyond that is dropped and counted, as a radio's full buffer drops.

Independent of companion's framer on purpose (sitl_mock imports nothing from companion).
"""

from __future__ import annotations

import asyncio
import os
import pty
import tty
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import CRC_LEN, HEADER_LEN_V1, HEADER_LEN_V2, MAGIC_V1, MAGIC_V2, SIGNATURE_LEN
from sitl_mock.codec import _crc_x25 as crc_x25

MAX_PENDING_BYTES = 16384  # bytes that may wait to be written before frames are dropped
READ_CHUNK_BYTES = 4096


class StreamError(Exception):
    """The stream could not be opened (no device, busy port); one line."""


class Framer:
    """Byte stream -> packets (whole frames, and the garbage between them); see module doc."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        n, start, i = len(buf), 0, 0
        while i < n:
            i = min((k for k in (buf.find(MAGIC_V2, i), buf.find(MAGIC_V1, i)) if k >= 0),
                    default=n)
            if i >= n:
                break
            length = _frame_length(buf, i)
            if length == 0:  # incomplete: wait for the rest
                break
            if length < 0:  # not a frame
                i += 1
                continue
            if i > start:
                out.append(bytes(buf[start:i]))
                self.garbage_bytes += i - start
            out.append(bytes(buf[i:i + length]))
            i += length
            start = i
        keep = min(i, n)
        if keep > start:
            out.append(bytes(buf[start:keep]))
            self.garbage_bytes += keep - start
        del buf[:keep]
        return out


def _frame_length(buf: bytearray, i: int) -> int:
    """Length of the valid frame at ``i``, 0 if not complete yet, -1 if no frame starts there."""
    avail = len(buf) - i
    if avail < 3:
        return 0
    if buf[i] == MAGIC_V2:
        if buf[i + 2] & ~mavlink.MAVLINK_IFLAG_SIGNED:
            return -1
        sig = SIGNATURE_LEN if buf[i + 2] else 0
        body_end = i + HEADER_LEN_V2 + buf[i + 1]
        if avail < HEADER_LEN_V2 + buf[i + 1] + CRC_LEN + sig:
            return 0
        msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
    else:
        sig = 0
        body_end = i + HEADER_LEN_V1 + buf[i + 1]
        if avail < HEADER_LEN_V1 + buf[i + 1] + CRC_LEN:
            return 0
        msg_id = buf[i + 5]
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None:
        return -1
    crc = crc_x25(bytes(buf[i + 1:body_end]) + bytes((cls.crc_extra,)))
    if crc != buf[body_end] | (buf[body_end + 1] << 8):
        return -1
    return body_end + CRC_LEN + sig - i


class _FdWriter:
    """Whole-frame, non-blocking writes to a file descriptor with a bounded backlog."""

    def __init__(self, loop: asyncio.AbstractEventLoop, fd: int) -> None:
        self.loop, self.fd = loop, fd
        self.pending = bytearray()
        self.dropped = 0
        self.errors = 0

    def write(self, data: bytes) -> None:
        if len(self.pending) + len(data) > MAX_PENDING_BYTES:
            self.dropped += 1
            return
        if self.pending:
            self.pending += data
            return
        try:
            n = os.write(self.fd, data)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            self.errors += 1
            return
        if n < len(data):
            self.pending += data[n:]
            self.loop.add_writer(self.fd, self._drain)

    def _drain(self) -> None:
        try:
            n = os.write(self.fd, self.pending)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.errors += 1
            n = len(self.pending)
        del self.pending[:n]
        if not self.pending:
            self.loop.remove_writer(self.fd)


class SerialStream:
    """The onboard link on a serial device, or on the master end of a new pseudo-terminal."""

    def __init__(self, spec: str, on_packet: Callable[[bytes], None]) -> None:
        self.spec = spec  # "pty" or DEVICE[:BAUD]
        self.on_packet = on_packet
        self.framer = Framer()
        self.path = ""  # the device the client opens (the pty's slave end)
        self._fd = -1
        self._keep: list[Any] = []  # the pty's slave fd / the pyserial port: closed at the end
        self._writer: _FdWriter | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.read_errors = 0

    def open(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        if self.spec == "pty":
            master, slave = pty.openpty()
            tty.setraw(slave)  # no echo, no line editing: bytes pass unchanged
            self._fd, self.path = master, os.ttyname(slave)
            self._keep.append(slave)  # held open: the master never reads EIO between clients
        else:
            self._fd, self.path = self._open_device(self.spec)
        os.set_blocking(self._fd, False)
        self._writer = _FdWriter(loop, self._fd)
        loop.add_reader(self._fd, self._readable)

    def _open_device(self, spec: str) -> tuple[int, str]:
        import serial  # pyserial

        device, sep, baud = spec.rpartition(":")
        if not sep or not baud.isdigit():
            device, baud = spec, "921600"
        try:
            port = serial.Serial(device, int(baud), timeout=0, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise StreamError(f"cannot open serial port {device}: "
                              f"{str(exc).splitlines()[0]}") from None
        self._keep.append(port)
        return port.fileno(), device

    def _readable(self) -> None:
        try:
            data = os.read(self._fd, READ_CHUNK_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: the device went away
            self.read_errors += 1
            if self._loop is not None:
                self._loop.remove_reader(self._fd)
            return
        for packet in self.framer.feed(data):
            self.on_packet(packet)

    def write(self, data: bytes) -> None:
        if self._writer is not None:
            self._writer.write(data)

    @property
    def tx_dropped(self) -> int:
        return self._writer.dropped if self._writer is not None else 0

    def close(self) -> None:
        if self._loop is not None and self._fd >= 0:
            self._loop.remove_reader(self._fd)
            self._loop.remove_writer(self._fd)
        for item in self._keep:
            if isinstance(item, int):
                os.close(item)
            else:
                item.close()
        if self.spec == "pty" and self._fd >= 0:
            os.close(self._fd)
        self._keep, self._fd = [], -1


class _TcpClient(asyncio.Protocol):
    def __init__(self, server: TcpStream) -> None:
        self.server = server
        self.framer = Framer()
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.server.clients.append(self)

    def data_received(self, data: bytes) -> None:
        for packet in self.framer.feed(data):
            self.server.on_packet(packet)

    def connection_lost(self, exc: Exception | None) -> None:
        if self in self.server.clients:
            self.server.clients.remove(self)


class TcpStream:
    """The onboard link as a TCP server: every connected client hears every frame."""

    def __init__(self, host: str, port: int, on_packet: Callable[[bytes], None]) -> None:
        self.host, self.port = host, port
        self.on_packet = on_packet
        self.clients: list[_TcpClient] = []
        self.bound: tuple[str, int] | None = None
        self.tx_dropped = 0
        self._server: asyncio.AbstractServer | None = None

    async def open(self, loop: asyncio.AbstractEventLoop) -> None:
        try:
            self._server = await loop.create_server(lambda: _TcpClient(self), self.host, self.port)
        except OSError as exc:
            raise StreamError(f"TCP port {self.port} on {self.host} cannot be served "
                              f"({exc.strerror or exc})") from None
        sock = self._server.sockets[0].getsockname()
        self.bound = (sock[0], sock[1])

    def write(self, data: bytes) -> None:
        for client in self.clients:
            t = client.transport
            if t is None or t.is_closing():
                continue
            if t.get_write_buffer_size() + len(data) > MAX_PENDING_BYTES:
                self.tx_dropped += 1
                continue
            t.write(data)

    def close(self) -> None:
        for client in list(self.clients):
            if client.transport is not None:
                client.transport.close()
        if self._server is not None:
            self._server.close()
            self._server = None
