"""Asyncio UDP edge: MAVLink-style URLs and a datagram endpoint that only shuttles bytes.

URL forms (parsed by companion/io/url.py, the one parser of every command; TCP and serial are
companion/io/stream.py):

* ``udpin://HOST:PORT``, ``udp://:PORT``, ``udp:HOST:PORT`` or ``udpin:HOST:PORT`` -- listen on HOST:PORT; reply to the address
  that last sent a *valid* frame. The endpoint cannot judge validity itself (it knows no
  MAVLink), so the driver calls :meth:`UdpLink.set_peer` when the session says a
  datagram came from the autopilot (``ReceiveResult.from_autopilot``); garbage or a
  stranger's frames therefore never redirect us.
* ``udpout://HOST:PORT`` or ``udpout:HOST:PORT`` -- send to HOST:PORT from an ephemeral port; the peer is fixed.

Construction does no I/O; ``await open_udp(url)`` binds the socket. Errors opening it
are one-line :class:`UdpOpenError` messages (:class:`PortBusyError` for a busy port).
"""

from __future__ import annotations

import asyncio
import errno
import socket
from collections import deque
from dataclasses import dataclass
from typing import Literal

from companion.io.url import LinkOpenError
from companion.io.url import parse_link_url as _parse_link

Address = tuple[str, int]


class UdpOpenError(LinkOpenError):
    """The endpoint could not be opened; ``str(exc)`` is one line for the user."""


class PortBusyError(UdpOpenError):
    """The local UDP port is already bound by another process."""


@dataclass(frozen=True, slots=True)
class UdpUrl:
    """A parsed ``udp:``/``udpin:``/``udpout:`` URL."""

    mode: Literal["in", "out"]
    host: str
    port: int

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"udp{self.mode}:{host}:{self.port}"


def parse_udp_url(url: str) -> UdpUrl:
    """Parse a UDP link URL with the one parser of every command (companion/io/url.py), where a
    bare ``udp:HOST:PORT`` listens; raise ValueError with a one-line message if malformed or not
    UDP.  Port 0 is allowed for listening (the OS picks a free port) but not for udpout.
    """
    parsed = _parse_link(url, "autopilot", "a UDP link")
    if parsed.kind not in ("udpin", "udpout"):
        raise ValueError(f"bad link URL {url!r}: {parsed.kind} is not a UDP link "
                         "(companion.io.links.open_link opens it)")
    return UdpUrl("in" if parsed.kind == "udpin" else "out", parsed.host, parsed.port)


@dataclass(frozen=True, slots=True)
class Datagram:
    """One received datagram and its sender."""

    data: bytes
    addr: Address


class _Protocol(asyncio.DatagramProtocol):
    """Hands datagrams to its link; keeps no state of its own."""

    def __init__(self, link: UdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._link._on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        self._link.errors_received += 1  # e.g. ICMP port unreachable: not fatal

    def connection_lost(self, exc: Exception | None) -> None:
        self._link._on_closed()


class UdpLink:
    """A bound UDP socket with a reply peer, a bounded receive queue and byte counters.

    When the queue is full the *oldest* datagram is dropped (and counted): for control,
    fresh state is worth more than stale state.
    """

    def __init__(self, url: UdpUrl, peer: Address | None, queue_size: int = 4096) -> None:
        self.url = url
        self._peer = peer
        self._queue: deque[Datagram] = deque()
        self._queue_size = queue_size
        self._ready = asyncio.Event()
        self._transport: asyncio.DatagramTransport | None = None
        self._closed = False
        self.rx_datagrams = 0
        self.rx_bytes = 0
        self.rx_dropped = 0
        self.tx_datagrams = 0
        self.tx_bytes = 0
        self.tx_errors = 0
        self.tx_no_peer = 0
        self.errors_received = 0

    # -- wiring (used by open_udp and the protocol)
    def _attach(self, transport: asyncio.DatagramTransport) -> None:
        self._transport = transport

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        self.rx_datagrams += 1
        self.rx_bytes += len(data)
        if len(self._queue) >= self._queue_size:
            self._queue.popleft()
            self.rx_dropped += 1
        self._queue.append(Datagram(bytes(data), addr))
        self._ready.set()

    def _on_closed(self) -> None:
        self._closed = True
        self._ready.set()

    # -- public
    @property
    def peer(self) -> Address | None:
        """Where :meth:`send` goes; None until a udpin link has heard a valid frame."""
        return self._peer

    def set_peer(self, addr: Address) -> None:
        """Adopt ``addr`` as reply address (udpin only; a udpout peer is fixed)."""
        if self.url.mode == "in":
            self._peer = addr

    @property
    def local_address(self) -> Address:
        if self._transport is None:
            raise RuntimeError("link not open")
        sockname = self._transport.get_extra_info("sockname")
        return sockname[0], sockname[1]

    @property
    def closed(self) -> bool:
        return self._closed

    def recv_nowait(self) -> Datagram | None:
        """The oldest queued datagram, or None."""
        return self._queue.popleft() if self._queue else None

    async def recv(self) -> Datagram:
        """Wait for the next datagram; raise ConnectionError once closed and drained."""
        while not self._queue:
            if self._closed:
                raise ConnectionError("UDP link closed")
            self._ready.clear()
            await self._ready.wait()
        return self._queue.popleft()

    def send(self, data: bytes) -> bool:
        """Send one datagram to the peer; False (counted) if there is none or it failed."""
        if self._peer is None:
            self.tx_no_peer += 1
            return False
        if self._transport is None or self._closed:
            self.tx_errors += 1
            return False
        try:
            self._transport.sendto(data, self._peer)
        except (OSError, ValueError, RuntimeError):
            self.tx_errors += 1
            return False
        self.tx_datagrams += 1
        self.tx_bytes += len(data)
        return True

    def close(self) -> None:
        if self._transport is not None and not self._closed:
            self._transport.close()
        self._closed = True
        self._ready.set()

    async def __aenter__(self) -> UdpLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()


async def _resolve(host: str, port: int) -> Address:
    loop = asyncio.get_running_loop()
    try:
        infos = await loop.getaddrinfo(host, port, family=socket.AF_INET, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise UdpOpenError(f"cannot resolve host {host!r}: {exc}") from None
    addr = infos[0][4]
    return str(addr[0]), int(addr[1])


async def open_udp(url: str | UdpUrl, *, queue_size: int = 4096) -> UdpLink:
    """Open a UDP link for ``url`` (see module docstring).

    Raises ValueError for a malformed URL, PortBusyError if the listening port is taken,
    UdpOpenError for any other failure to open (all with one-line messages).
    """
    parsed = url if isinstance(url, UdpUrl) else parse_udp_url(url)
    loop = asyncio.get_running_loop()
    if parsed.mode == "in":
        local = await _resolve(parsed.host, parsed.port)
        peer: Address | None = None
    else:
        peer = await _resolve(parsed.host, parsed.port)
        local = ("0.0.0.0", 0)
    link = UdpLink(parsed, peer, queue_size)
    try:
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(link), local_addr=local, family=socket.AF_INET
        )
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise PortBusyError(
                f"UDP port {local[0]}:{local[1]} is already in use (is another companion "
                "or ground station listening there?)"
            ) from None
        reason = exc.strerror or str(exc)
        raise UdpOpenError(f"cannot open {parsed}: {reason}") from None
    link._attach(transport)
    return link
