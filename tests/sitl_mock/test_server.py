"""The edge's routing rules, with fake transports (no sockets): who gets the mock's datagrams."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import ONBOARD
from sitl_mock.codec import Encoder
from sitl_mock.config import default_config
from sitl_mock.server import MockServer, Peers, RunOptions

CLIENT = ("127.0.0.1", 40000)


class FakeTransport:
    def __init__(self) -> None:
        self.sent: list[tuple[bytes, tuple[str, int]]] = []

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sent.append((data, addr))

    def close(self) -> None:
        pass


def make_server() -> tuple[MockServer, list[FakeTransport]]:
    server = MockServer(default_config(), RunOptions())
    fakes = [FakeTransport(), FakeTransport()]
    server.transports = fakes  # type: ignore[assignment]
    server.sim_now = lambda: server.ap.t_s  # type: ignore[method-assign]
    return server, fakes


def test_peers_start_with_the_configured_remote() -> None:
    assert Peers(("127.0.0.1", 14540)).destinations() == [("127.0.0.1", 14540)]


def test_peers_learn_a_sender_once_and_are_capped() -> None:
    peers = Peers(("127.0.0.1", 14540), cap=2)
    for port in (1, 2, 2, 3):
        peers.note_valid(("127.0.0.1", port))
    assert peers.destinations() == [("127.0.0.1", 14540), ("127.0.0.1", 2), ("127.0.0.1", 3)]


def test_garbage_never_redirects_a_link() -> None:
    server, _fakes = make_server()
    server.on_datagram(ONBOARD, b"\xfd\x09garbage garbage", CLIENT)
    assert CLIENT not in server.peers[ONBOARD].destinations()


def test_a_good_frame_adds_its_sender_and_gets_the_reply() -> None:
    server, fakes = make_server()
    ping = Encoder(255, 190).encode(mavlink.MAVLink_ping_message(5, 1, 0, 0))
    server.on_datagram(ONBOARD, ping, CLIENT)
    assert CLIENT in server.peers[ONBOARD].destinations()
    assert any(addr == CLIENT and data[7] == mavlink.MAVLINK_MSG_ID_PING
               for data, addr in fakes[ONBOARD].sent)
