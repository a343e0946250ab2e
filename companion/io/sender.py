"""Blocking, send-only links for ``companion replay --to``: UDP out, TCP client, serial port.

Replay paces frames with ``time.sleep`` (companion/replay.py ``restream``), so a plain blocking
sender is the simplest thing that is right: one frame per call, written whole.  A serial port
slower than the recording (57600 baud against a 921600 recording) blocks in ``send`` and the
re-stream runs late rather than dropping frames; a TCP server that stops reading does the same.
Failures to open are :class:`~companion.io.url.LinkOpenError` with one line.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from companion.io.stream import TCP_CONNECT_TIMEOUT_S, open_serial_port
from companion.io.url import LinkOpenError, LinkUrl


@dataclass
class Sender:
    """``send(frame)`` writes one frame; ``close()`` releases the socket or the port."""

    url: LinkUrl
    send: Callable[[bytes], object]
    close: Callable[[], object] = field(default=lambda: None)

    def __enter__(self) -> Sender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_sender(url: LinkUrl) -> Sender:
    """A blocking sender for a send-capable ``url`` (udpout, tcp, serial)."""
    if url.kind == "serial":
        port = open_serial_port(url)
        port.timeout = None
        port.write_timeout = None  # block until written: replay is paced, never dropped
        return Sender(url, port.write, port.close)
    if url.kind == "tcp":
        try:
            sock = socket.create_connection((url.host, url.port), TCP_CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise LinkOpenError(f"cannot connect to {url}: {exc.strerror or exc}") from None
        sock.settimeout(None)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return Sender(url, sock.sendall, sock.close)
    if url.kind != "udpout":
        raise ValueError(f"{url} cannot be sent to")
    try:
        infos = socket.getaddrinfo(url.host, url.port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise LinkOpenError(f"cannot resolve host {url.host!r}: {exc}") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    return Sender(url, lambda frame: sock.sendto(frame, addr), sock.close)
