"""The byte-stream edge (companion/io/stream.py, io/sender.py) on real sockets and a real
pseudo-terminal pair: frames written in pieces and with noise come out whole, frames sent arrive
whole, the end of the stream closes the link with a reason, and replay --to streams the tlog."""

from __future__ import annotations

import asyncio
import os
import pty
import select
import socket
import threading
import tty
from pathlib import Path

import pytest

from companion.io.links import open_link
from companion.io.sender import open_sender
from companion.io.url import LinkOpenError, parse_link_url
from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d

TX = MavlinkCodec(1, 1)
FRAMES = [TX.encode(d.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)),
          TX.encode(d.MAVLink_local_position_ned_message(5, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0)),
          TX.encode(d.MAVLink_attitude_quaternion_message(5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))]
NOISY = b"\x00\r\nboot\xfd\x09" + FRAMES[0] + b"\x55" + FRAMES[1] + FRAMES[2]


def pieces(data: bytes, size: int = 7) -> list[bytes]:
    return [data[i:i + size] for i in range(0, len(data), size)]


async def read_frames(link: object, n: int) -> tuple[list[bytes], list[str]]:
    """Packets off the link through a codec: (valid frames, defect kinds) until ``n`` frames."""
    rx = MavlinkCodec(1, 191)
    frames: list[bytes] = []
    errors: list[str] = []
    while len(frames) < n:
        packet = await asyncio.wait_for(link.recv(), 10)  # type: ignore[attr-defined]
        result = rx.decode(packet.data)
        frames += [f.frame for f in result.frames]
        errors += result.errors
    return frames, errors


def test_tcp_link_frames_a_noisy_stream_and_writes_whole_frames() -> None:
    async def main() -> None:
        got: list[bytes] = []
        done = asyncio.Event()

        async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            for piece in pieces(NOISY):
                writer.write(piece)
                await writer.drain()
                await asyncio.sleep(0.001)
            got.append(await reader.readexactly(len(FRAMES[0])))
            writer.close()
            done.set()

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        link = await open_link(f"tcp://127.0.0.1:{port}")
        frames, errors = await read_frames(link, 3)
        assert frames == FRAMES and "garbage" in errors
        assert link.send(FRAMES[0]) and link.tx_bytes == len(FRAMES[0])
        await asyncio.wait_for(done.wait(), 10)
        assert got == [FRAMES[0]]
        with pytest.raises(ConnectionError, match="closed"):  # the server hung up
            while True:
                await asyncio.wait_for(link.recv(), 10)
        assert not link.send(FRAMES[0])  # counted, never raises
        link.close()
        server.close()

    asyncio.run(main())


def raw_pty() -> tuple[int, str]:
    master, slave = pty.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    return master, path


def read_exactly(fd: int, n: int) -> bytes:
    data = b""
    while len(data) < n:
        ready, _, _ = select.select([fd], [], [], 10)
        assert ready, f"only {len(data)} of {n} bytes"
        data += os.read(fd, n - len(data))
    return data


def test_serial_link_over_a_pty_frames_what_arrives_and_writes_whole_frames() -> None:
    master, path = raw_pty()

    async def main() -> None:
        link = await open_link(f"serial://{path}:921600")
        for piece in pieces(NOISY, 5):
            os.write(master, piece)
        frames, errors = await read_frames(link, 3)
        assert frames == FRAMES and "garbage" in errors
        assert link.framer.garbage_bytes == len(NOISY) - sum(map(len, FRAMES))  # 10 bytes
        for frame in FRAMES:
            assert link.send(frame)
        assert read_exactly(master, sum(map(len, FRAMES))) == b"".join(FRAMES)
        link.close()

    try:
        asyncio.run(main())
    finally:
        os.close(master)


def test_a_second_program_on_the_same_serial_port_is_refused() -> None:
    master, path = raw_pty()

    async def main() -> None:
        first = await open_link(f"serial:{path}:57600")
        with pytest.raises(LinkOpenError, match="another program"):
            await open_link(f"serial:{path}:57600")
        first.close()

    try:
        asyncio.run(main())
    finally:
        os.close(master)


def test_replay_sender_writes_frames_whole_over_serial_and_tcp() -> None:
    master, path = raw_pty()
    try:
        with open_sender(parse_link_url(f"serial://{path}:115200", "replay", "--to")) as sender:
            for frame in FRAMES:
                sender.send(frame)
            assert read_exactly(master, sum(map(len, FRAMES))) == b"".join(FRAMES)
    finally:
        os.close(master)
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        with open_sender(parse_link_url(f"tcp://127.0.0.1:{port}", "replay", "--to")) as sender:
            conn, _ = server.accept()
            for frame in FRAMES:
                sender.send(frame)
        with conn:
            conn.settimeout(10)
            data = b""
            while chunk := conn.recv(4096):
                data += chunk
    assert data == b"".join(FRAMES)


def test_replay_to_tcp_sends_every_recorded_frame(tmp_path: Path) -> None:
    from companion.flightlog.tlog import scan_tlog
    from tests.flightlog.test_replay import _cli, _flight

    tlog = _flight(tmp_path, seconds=1.0, truth=False)
    scan = scan_tlog(tlog)
    expected = b"".join(bytes(scan.frame(i)) for i in range(scan.n_frames))
    received = bytearray()
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]

        def accept() -> None:
            conn, _ = server.accept()
            with conn:
                while chunk := conn.recv(65536):
                    received.extend(chunk)

        t = threading.Thread(target=accept)
        t.start()
        code = _cli(["replay", str(tlog), "--to", f"tcp://127.0.0.1:{port}", "--speed", "50",
                     "--allow-commands"])  # every frame, the recorded commands too
        t.join(timeout=30)
    assert code == 0 and bytes(received) == expected and scan.n_frames > 10


@pytest.mark.parametrize("url", ["udp://:0", "udpin://:0", "udpin://0.0.0.0:0"])
def test_mavsdk_udp_forms_listen_on_every_interface(url: str) -> None:
    async def main() -> None:
        link = await open_link(url)
        try:
            host, port = link.local_address  # type: ignore[union-attr]
            assert host == "0.0.0.0"
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(FRAMES[0], ("127.0.0.1", port))
            assert (await asyncio.wait_for(link.recv(), 10)).data == FRAMES[0]
        finally:
            link.close()

    asyncio.run(main())


def test_a_slow_serial_line_drops_whole_frames_instead_of_queueing_stale_ones() -> None:
    """Nobody reads the pty: once the kernel's buffer is full, at most 0.1 s of 57600-baud line
    time waits with us and every further frame is dropped whole and counted; what did go out is
    whole frames only."""
    from companion.io.stream import serial_tx_limit_bytes
    from companion.link.framing import StreamFramer

    master, path = raw_pty()
    frame = FRAMES[1]

    async def main() -> tuple[int, int]:
        link = await open_link(f"serial://{path}:57600")
        for _ in range(2000):
            assert link.send(frame) or link.tx_dropped > 0
            assert link.tx_pending <= serial_tx_limit_bytes(57600)
        sent, dropped = link.tx_datagrams, link.tx_dropped
        framer = StreamFramer()
        out: list[bytes] = []
        while select.select([master], [], [], 0.5)[0]:  # drain what reached the line
            out += framer.feed(os.read(master, 65536))
            await asyncio.sleep(0)  # let the link write what it kept back
        link.close()
        assert framer.garbage_bytes == 0 and framer.pending_bytes == 0
        assert out == [frame] * sent
        return sent, dropped

    try:
        sent, dropped = asyncio.run(main())
    finally:
        os.close(master)
    assert dropped > 0 and sent + dropped == 2000
