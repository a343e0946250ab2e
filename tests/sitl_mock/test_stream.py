"""The mock's own stream framer (sitl_mock/stream.py): whole frames out of any split, the bytes
between frames handed out for the decoder to count; and the pseudo-terminal it serves."""

from __future__ import annotations

import asyncio
import os
import select

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Decoder, Encoder
from sitl_mock.stream import Framer, SerialStream

ENC = Encoder(255, 190)
FRAMES = [ENC.encode(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)),
          ENC.encode(mavlink.MAVLink_set_attitude_target_message(
              5, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 0.5)),
          ENC.encode(mavlink.MAVLink_system_time_message(0, 1234))]


def test_nothing_in_nothing_out() -> None:
    assert Framer().feed(b"") == []


@pytest.mark.parametrize("size", [1, 2, 5, 13, 1000])
def test_frames_in_pieces_with_noise_come_out_whole(size: int) -> None:
    data = b"\x00noise\xfd\x02" + FRAMES[0] + b"\x55" + FRAMES[1] + FRAMES[2]
    framer, out = Framer(), []
    for i in range(0, len(data), size):
        out += framer.feed(data[i:i + size])
    assert [p for p in out if p in FRAMES] == FRAMES
    assert b"".join(out) == data and framer.garbage_bytes == 9
    decoder = Decoder()
    msgs = [m for p in out for m in decoder.decode_datagram(p)]
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "SET_ATTITUDE_TARGET", "SYSTEM_TIME"]
    assert decoder.counters.garbage >= 1


def test_a_false_start_waits_for_its_length_then_costs_one_byte() -> None:
    """A stray 0xFE claims a 261-byte MAVLink 1 frame: the frames behind it come out once that
    many bytes are there (the CRC fails), none lost."""
    framer = Framer()
    assert framer.feed(b"\xfe" + FRAMES[0]) == []  # cannot tell yet
    out = framer.feed(b"".join(FRAMES * 4))
    assert out[0] == b"\xfe" and out[1:] == [FRAMES[0]] + FRAMES * 4


def test_pty_stream_hands_packets_over_and_writes_frames() -> None:
    got: list[bytes] = []

    async def main() -> None:
        stream = SerialStream("pty", got.append)
        stream.open(asyncio.get_running_loop())
        try:
            assert stream.path.startswith("/dev/")
            fd = os.open(stream.path, os.O_RDWR | os.O_NOCTTY)
            try:
                os.write(fd, b"".join(FRAMES))
                for _ in range(100):
                    if len(got) >= len(FRAMES):
                        break
                    await asyncio.sleep(0.02)
                stream.write(FRAMES[0])
                ready, _, _ = select.select([fd], [], [], 10)
                assert ready and os.read(fd, 4096) == FRAMES[0]
            finally:
                os.close(fd)
        finally:
            stream.close()

    asyncio.run(main())
    assert got == FRAMES
