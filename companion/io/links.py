"""Open the link a URL names (companion/io/url.py): UDP in/out, TCP client or serial port.

Every link has the interface the flight loop uses (``recv``, ``recv_nowait``, ``send``,
``set_peer``, ``close``, ``url``, ``closed``, ``rx_datagrams``, ``rx_dropped``): a
:class:`~companion.io.udp.UdpLink` for UDP, a :class:`~companion.io.stream.StreamLink` (framed
byte stream) for TCP and serial.  Opening does the I/O; failures are :class:`LinkOpenError` with
one line (a busy UDP port is its subclass PortBusyError).
"""

from __future__ import annotations

from companion.io.stream import StreamLink, open_serial, open_tcp
from companion.io.udp import UdpLink, UdpUrl, open_udp
from companion.io.url import LinkOpenError, LinkUrl, Role, parse_link_url

Link = UdpLink | StreamLink

__all__ = ["Link", "LinkOpenError", "LinkUrl", "open_link", "parse_link_url"]


async def open_link(url: str | LinkUrl, role: Role = "autopilot", option: str = "--target",
                    *, queue_size: int = 4096) -> Link:
    """Parse (if a string) and open ``url``; ValueError if malformed or refused for ``role``."""
    parsed = url if isinstance(url, LinkUrl) else parse_link_url(url, role, option)
    if parsed.kind == "tcp":
        return await open_tcp(parsed, queue_size=queue_size)
    if parsed.kind == "serial":
        return await open_serial(parsed, queue_size=queue_size)
    mode = "in" if parsed.kind == "udpin" else "out"
    return await open_udp(UdpUrl(mode, parsed.host, parsed.port), queue_size=queue_size)
