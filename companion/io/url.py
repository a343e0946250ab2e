"""One parser for every link a command takes (``run --target``, ``run --reference-link``,
``identify --target``, ``replay --to``): the URL forms MAVProxy/mavutil and MAVSDK users type.

==================================  ===========================================================
form                                meaning
==================================  ===========================================================
``udpin://HOST:PORT``               listen on HOST:PORT; reply to whoever sent a valid frame
``udpin://:PORT``, ``udp://:PORT``  the same on every interface (0.0.0.0); ``udp://`` is MAVSDK's
``udp://HOST:PORT``                 MAVSDK: listen on HOST:PORT (as ``udpin://``)
``udpin:HOST:PORT``                 mavutil spelling of ``udpin://HOST:PORT``
``udpout://HOST:PORT``              send to HOST:PORT (from an ephemeral port); also ``udpout:``
``tcp://HOST:PORT``                 TCP client: connect to HOST:PORT (mavlink-router, a SITL)
``serial:///dev/ttyACM0:921600``    serial device at a baud rate; also ``serial:/dev/ttyUSB0:57600``
``udp:HOST:PORT``                   the old form: its meaning is the command's (see below)
==================================  ===========================================================

Why ``udp:HOST:PORT`` depends on the command: it is what each command always meant by it, so
scripts keep working: ``run``/``identify`` *listen* there (as mavutil's ``udp:`` does), while
``replay --to`` *sends* there (it had no other UDP form).  The ``udp://`` form is MAVSDK's and
always listens.  Each command then refuses, with one line saying why, the forms it cannot use
(:data:`ROLES`): ``replay --to`` only sends, so it refuses listening forms; the reference link
only receives, so it refuses ``udpout``.

Pure: no socket is opened and no name resolved here (``companion.io.links`` opens).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

Kind = Literal["udpin", "udpout", "tcp", "serial"]
Role = Literal["autopilot", "reference", "replay"]

MIN_BAUD = 50  # lowest rate accepted, baud (standard termios rates start at B50)
MAX_BAUD = 4_000_000  # highest rate accepted, baud (Linux B4000000)

URL_HELP = ("udpin://HOST:PORT or udp://:PORT (listen), udpout://HOST:PORT (send to), "
            "tcp://HOST:PORT (TCP client), serial:///dev/ttyACM0:921600 (device:baud)")

#: ``--help`` of each link option: the forms it takes, and what the old ``udp:HOST:PORT`` means.
OPTION_HELP: dict[str, str] = {
    "autopilot": "autopilot link: " + URL_HELP + "; the old udp:HOST:PORT and udpin:HOST:PORT "
                 "listen too",
    "reference": "a separate link for the target's reports (received only): udpin://HOST:PORT, "
                 "udp://:PORT, tcp://HOST:PORT or serial://DEVICE:BAUD; udp:HOST:PORT listens",
    "replay": "re-stream onto udpout://HOST:PORT (the old udp:HOST:PORT sends too), "
              "tcp://HOST:PORT or serial:///dev/ttyUSB0:57600; listening forms are refused",
}


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed link: UDP in/out (host, port), TCP client (host, port) or serial (device, baud)."""

    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    text: str = field(default="", compare=False)  # as the user typed it (for messages)

    @property
    def is_stream(self) -> bool:
        """True for byte streams (TCP, serial): MAVLink frames need framing there."""
        return self.kind in ("tcp", "serial")

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.kind}://{host}:{self.port}"


@dataclass(frozen=True, slots=True)
class RoleRules:
    """What one command's link option makes of the forms: bare ``udp:`` and the refusals."""

    bare_udp: Literal["udpin", "udpout"]  # what ``udp:HOST:PORT`` means for it
    refused: dict[str, str]  # kind -> why it is refused (one line)


#: The link options of the commands and what each accepts (the rest is refused with the reason).
ROLES: dict[str, RoleRules] = {
    "autopilot": RoleRules("udpin", {}),  # run --target, identify --target: everything
    "reference": RoleRules("udpin", {
        "udpout": "the reference link only receives (nothing is sent on it, so a udpout link "
                  "would never be answered); listen with udpin://HOST:PORT",
    }),
    "replay": RoleRules("udpout", {
        "udpin": "replay sends and never listens for a peer; give where to send: "
                 "udpout://HOST:PORT, tcp://HOST:PORT or serial://DEVICE:BAUD",
    }),
}

class LinkOpenError(OSError):
    """A link could not be opened (busy port, no device, refused connection); one line."""


_SCHEME = re.compile(r"^([A-Za-z]+):(//)?(.*)$", re.DOTALL)


def parse_link_url(text: str, role: Role = "autopilot", option: str = "--target") -> LinkUrl:
    """Parse ``text`` for a command's link ``option``; ValueError with one line if not usable.

    ``role`` decides what ``udp:HOST:PORT`` means and which kinds are refused (:data:`ROLES`).
    """
    rules = ROLES[role]
    url = _parse(text, option, rules.bare_udp)
    why = rules.refused.get(url.kind)
    if why is not None:
        raise ValueError(f"{option} {text!r} is refused: {why}")
    return url


def _parse(text: object, option: str, bare_udp: Kind) -> LinkUrl:
    def bad(why: str) -> ValueError:
        return ValueError(f"bad link URL {text!r} for {option}: {why}")

    if not isinstance(text, str) or not text.strip():
        raise bad(f"expected {URL_HELP}")
    if any(c.isspace() for c in text):
        raise bad("no spaces allowed")
    m = _SCHEME.match(text)
    if m is None:
        raise bad(f"no scheme; expected {URL_HELP}")
    scheme, slashes, rest = m.group(1).lower(), bool(m.group(2)), m.group(3)
    if scheme == "serial":
        return _serial(text, rest, bad)
    kinds: dict[str, Kind] = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcp",
                              "udp": "udpin" if slashes else bare_udp}
    kind = kinds.get(scheme)
    if kind is None:
        raise bad(f"unknown scheme {scheme!r}; expected {URL_HELP}")
    host, port = _host_port(rest, bad, allow_empty_host=slashes and kind == "udpin")
    if kind == "udpin":
        host = host or "0.0.0.0"
    elif port == 0:
        raise bad(f"port 0 cannot be {'connected' if kind == 'tcp' else 'sent'} to")
    return LinkUrl(kind, host=host, port=port, text=text)


def _host_port(rest: str, bad: Callable[[str], ValueError], *,
               allow_empty_host: bool) -> tuple[str, int]:
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise bad("expected HOST:PORT")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host and not allow_empty_host:
        raise bad("no host (only udpin:// and udp:// may leave it out: listen on every interface)")
    if "/" in host or "[" in host or "]" in host:
        raise bad(f"bad host {host!r}")
    if not port_text.isdigit():
        raise bad(f"port {port_text!r} is not a number")
    port = int(port_text)
    if not 0 <= port <= 65535:
        raise bad(f"port {port} outside 0..65535")
    return host, port


def _serial(text: str, rest: str, bad: Callable[[str], ValueError]) -> LinkUrl:
    """``serial:///dev/X:BAUD`` (``//`` then an absolute path) or ``serial:/dev/X:BAUD``."""
    device, sep, baud_text = rest.rpartition(":")
    if not sep:
        raise bad("no baud rate: expected serial:///dev/DEVICE:BAUD (e.g. "
                  "serial:///dev/ttyACM0:921600)")
    if not device:
        raise bad("no device: expected serial:///dev/DEVICE:BAUD")
    if not device.startswith("/"):
        raise bad(f"device {device!r} is not an absolute path (serial:///dev/ttyACM0:921600)")
    if not baud_text.isdigit():
        raise bad(f"baud rate {baud_text!r} is not a number")
    baud = int(baud_text)
    if not MIN_BAUD <= baud <= MAX_BAUD:
        raise bad(f"baud rate {baud} outside {MIN_BAUD}..{MAX_BAUD}")
    return LinkUrl("serial", device=device, baud=baud, text=text)
