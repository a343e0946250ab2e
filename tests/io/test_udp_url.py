"""URL parsing: the forms MAVLink users type, and one-line errors for the rest."""

from __future__ import annotations

import pytest

from companion.io.udp import UdpUrl, parse_udp_url


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udp:127.0.0.1:14540", UdpUrl("in", "127.0.0.1", 14540)),
        ("udpin:0.0.0.0:14550", UdpUrl("in", "0.0.0.0", 14550)),
        ("udpout:10.0.0.2:14580", UdpUrl("out", "10.0.0.2", 14580)),
        ("UDPIN:localhost:0", UdpUrl("in", "localhost", 0)),
        ("udp://127.0.0.1:14540", UdpUrl("in", "127.0.0.1", 14540)),
        ("udpin:[::1]:14540", UdpUrl("in", "::1", 14540)),
    ],
)
def test_good_urls(url: str, expected: UdpUrl) -> None:
    assert parse_udp_url(url) == expected


@pytest.mark.parametrize(
    "url",
    [
        "", "14540", "tcp:127.0.0.1:5760", "udp:127.0.0.1", "udp::14540", "udp:127.0.0.1:port",
        "udp:127.0.0.1:70000", "udpout:127.0.0.1:0", "udp:127.0.0.1:-1", "serial:/dev/ttyACM0:57600",
        "udp:bad host:14540",
    ],
)
def test_bad_urls_raise_value_error_with_one_line(url: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_udp_url(url)
    assert "\n" not in str(info.value) and "bad link URL" in str(info.value)


def test_url_prints_back() -> None:
    assert str(parse_udp_url("udp:127.0.0.1:14540")) == "udpin:127.0.0.1:14540"
