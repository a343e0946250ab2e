"""Real UDP sockets on 127.0.0.1 with OS-chosen free ports (never 14540/14550)."""

from __future__ import annotations

import asyncio
import socket

import pytest

from companion.io.udp import PortBusyError, UdpOpenError, open_udp
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.session import OffboardSession


def _plain_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def test_listen_receive_and_reply_to_adopted_peer() -> None:
    async def run() -> None:
        link = await open_udp("udpin:127.0.0.1:0")
        host, port = link.local_address
        peer = _plain_socket()
        try:
            assert link.send(b"x") is False and link.tx_no_peer == 1  # nobody heard yet
            peer.sendto(b"hello", (host, port))
            dgram = await asyncio.wait_for(link.recv(), 2.0)
            assert dgram.data == b"hello" and dgram.addr == peer.getsockname()
            link.set_peer(dgram.addr)
            assert link.send(b"reply")
            data, _ = await asyncio.get_running_loop().run_in_executor(None, peer.recvfrom, 100)
            assert data == b"reply"
            assert (link.rx_bytes, link.tx_bytes, link.rx_datagrams, link.tx_datagrams) == (5, 5, 1, 1)
        finally:
            peer.close()
            link.close()

    asyncio.run(run())


def test_udpout_sends_first_and_receives_replies() -> None:
    async def run() -> None:
        server = _plain_socket()
        host, port = server.getsockname()
        link = await open_udp(f"udpout:{host}:{port}")
        try:
            assert link.send(b"ping")
            data, addr = await asyncio.get_running_loop().run_in_executor(None, server.recvfrom, 100)
            assert data == b"ping"
            server.sendto(b"pong", addr)
            assert (await asyncio.wait_for(link.recv(), 2.0)).data == b"pong"
            link.set_peer(("127.0.0.1", 9))  # udpout peer is fixed
            assert link.peer == (host, port)
        finally:
            server.close()
            link.close()

    asyncio.run(run())


def test_busy_port_is_a_one_line_error() -> None:
    holder = _plain_socket()
    port = holder.getsockname()[1]

    async def run() -> None:
        await open_udp(f"udpin:127.0.0.1:{port}")

    try:
        with pytest.raises(PortBusyError) as info:
            asyncio.run(run())
    finally:
        holder.close()
    message = str(info.value)
    assert "\n" not in message and str(port) in message and "in use" in message
    assert isinstance(info.value, UdpOpenError)


def test_unresolvable_host_is_a_one_line_error() -> None:
    with pytest.raises(UdpOpenError) as info:
        asyncio.run(open_udp("udpin:no-such-host.invalid:0"))
    assert "\n" not in str(info.value)


def test_bad_url_is_value_error_before_any_io() -> None:
    with pytest.raises(ValueError):
        asyncio.run(open_udp("tcp:127.0.0.1:1"))


def test_full_queue_drops_oldest_and_counts() -> None:
    async def run() -> None:
        link = await open_udp("udpin:127.0.0.1:0", queue_size=3)
        sender = _plain_socket()
        try:
            for k in range(5):
                sender.sendto(bytes([k]), link.local_address)
            for _ in range(100):
                if link.rx_datagrams == 5:
                    break
                await asyncio.sleep(0.01)
            assert link.rx_dropped == 2
            assert [link.recv_nowait().data for _ in range(3)] == [b"\x02", b"\x03", b"\x04"]
        finally:
            sender.close()
            link.close()

    asyncio.run(run())


def test_garbage_from_a_stranger_never_redirects_replies() -> None:
    """The driver adopts a sender only when the session found a valid autopilot frame."""

    async def run() -> None:
        link = await open_udp("udpin:127.0.0.1:0")
        session = OffboardSession()
        autopilot, stranger = _plain_socket(), _plain_socket()
        px4 = MavlinkCodec(1, 1)
        hb = px4.encode(d.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3))
        try:
            autopilot.sendto(hb, link.local_address)
            stranger.sendto(b"\xfd\x09garbage", link.local_address)
            stranger.sendto(MavlinkCodec(66, 1).encode(d.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)),
                            link.local_address)
            for k in range(3):
                dgram = await asyncio.wait_for(link.recv(), 2.0)
                if session.receive_datagram(dgram.data, 0.1 * k).from_autopilot:
                    link.set_peer(dgram.addr)
            assert link.peer == autopilot.getsockname()
        finally:
            autopilot.close()
            stranger.close()
            link.close()

    asyncio.run(run())


def test_recv_after_close_raises_connection_error() -> None:
    async def run() -> None:
        link = await open_udp("udpin:127.0.0.1:0")
        link.close()
        with pytest.raises(ConnectionError):
            await asyncio.wait_for(link.recv(), 1.0)

    asyncio.run(run())
