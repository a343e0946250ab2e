"""The one link-URL parser (companion/io/url.py): every form accepted per command, every refusal
one line with its reason."""

from __future__ import annotations

import pytest

from companion.io.url import LinkUrl, parse_link_url


@pytest.mark.parametrize(("text", "expected"), [
    # MAVSDK forms
    ("udpin://0.0.0.0:14540", LinkUrl("udpin", host="0.0.0.0", port=14540)),
    ("udp://:14540", LinkUrl("udpin", host="0.0.0.0", port=14540)),
    ("udpin://:14540", LinkUrl("udpin", host="0.0.0.0", port=14540)),
    ("udp://127.0.0.1:14540", LinkUrl("udpin", host="127.0.0.1", port=14540)),
    ("udpout://10.0.0.2:14580", LinkUrl("udpout", host="10.0.0.2", port=14580)),
    ("tcp://127.0.0.1:5760", LinkUrl("tcp", host="127.0.0.1", port=5760)),
    ("tcp://localhost:5760", LinkUrl("tcp", host="localhost", port=5760)),
    ("serial:///dev/ttyACM0:921600", LinkUrl("serial", device="/dev/ttyACM0", baud=921600)),
    # mavutil forms
    ("serial:/dev/ttyUSB0:57600", LinkUrl("serial", device="/dev/ttyUSB0", baud=57600)),
    ("udp:127.0.0.1:14540", LinkUrl("udpin", host="127.0.0.1", port=14540)),  # run: listen
    ("udpin:0.0.0.0:0", LinkUrl("udpin", host="0.0.0.0", port=0)),  # OS picks the port
    ("udpout:localhost:14580", LinkUrl("udpout", host="localhost", port=14580)),
    ("UDPIN://[::1]:14540", LinkUrl("udpin", host="::1", port=14540)),
    ("tcp:127.0.0.1:5760", LinkUrl("tcp", host="127.0.0.1", port=5760)),
])
def test_autopilot_link_forms(text: str, expected: LinkUrl) -> None:
    assert parse_link_url(text, "autopilot", "--target") == expected


@pytest.mark.parametrize(("text", "kind"), [
    ("udp:127.0.0.1:14550", "udpout"),  # the old replay form keeps its meaning: send
    ("udpout://127.0.0.1:14550", "udpout"), ("tcp://127.0.0.1:5760", "tcp"),
    ("serial:///dev/ttyUSB0:57600", "serial"),
])
def test_replay_sends_where_it_is_told(text: str, kind: str) -> None:
    assert parse_link_url(text, "replay", "--to").kind == kind


@pytest.mark.parametrize(("text", "role", "option", "why"), [
    ("udpin://0.0.0.0:14550", "replay", "--to", "replay sends and never listens"),
    ("udp://:14550", "replay", "--to", "replay sends and never listens"),  # MAVSDK: listen
    ("udpin:127.0.0.1:5", "replay", "--to", "replay sends and never listens"),
    ("udpout://127.0.0.1:14550", "reference", "--reference-link", "only receives"),
])
def test_forms_a_command_cannot_use_are_refused_with_the_reason(
        text: str, role: str, option: str, why: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_link_url(text, role, option)  # type: ignore[arg-type]
    message = str(info.value)
    assert "\n" not in message and why in message and option in message and "refused" in message


@pytest.mark.parametrize(("text", "what"), [
    ("", "expected"), ("14540", "no scheme"), ("http://host:80", "unknown scheme"),
    ("udp:127.0.0.1", "HOST:PORT"), ("udp::14540", "no host"), ("udpout://:14540", "no host"),
    ("tcp://:5760", "no host"), ("udp:127.0.0.1:port", "not a number"),
    ("udp:127.0.0.1:70000", "outside 0..65535"), ("udpout:127.0.0.1:0", "port 0"),
    ("tcp://127.0.0.1:0", "port 0"), ("udp:bad host:14540", "no spaces"),
    ("serial:///dev/ttyACM0", "baud rate"), ("serial://dev/ttyACM0:57600", "absolute path"),
    ("serial:/dev/ttyACM0:fast", "not a number"), ("serial:/dev/ttyACM0:10", "outside"),
    ("serial:/dev/ttyACM0:9000000", "outside"), ("serial::57600", "serial:///dev/DEVICE:BAUD"),
])
def test_malformed_urls_are_one_line_errors(text: str, what: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_link_url(text, "autopilot", "--target")
    message = str(info.value)
    assert "\n" not in message and "bad link URL" in message and what in message


@pytest.mark.parametrize(("text", "printed"), [
    ("udp://:14540", "udpin://0.0.0.0:14540"), ("udpout:h:1", "udpout://h:1"),
    ("serial:/dev/ttyUSB0:57600", "serial:///dev/ttyUSB0:57600"),
    ("tcp://[::1]:5760", "tcp://[::1]:5760"),
])
def test_urls_print_in_one_canonical_form(text: str, printed: str) -> None:
    url = parse_link_url(text)
    assert str(url) == printed and parse_link_url(printed) == url


def test_only_tcp_and_serial_are_byte_streams() -> None:
    assert [parse_link_url(t).is_stream for t in
            ("udp://:1", "udpout://h:1", "tcp://h:1", "serial:/dev/x:9600")] == [
        False, False, True, True]
