"""Stream framing (companion/link/framing.py): literal bytes in any split -> whole frames out, the
bytes between frames handed out (and counted by the codec), at most one partial frame held."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.link.codec import MavlinkCodec
from companion.link.codec import dialect as d
from companion.link.framing import MAX_FRAME_BYTES, StreamFramer

TX = MavlinkCodec(1, 1)
HEARTBEAT = TX.encode(d.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
POSITION = TX.encode(d.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3))
ATTITUDE = TX.encode(d.MAVLink_attitude_quaternion_message(1000, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2,
                                                           0.3))
FRAMES = [HEARTBEAT, POSITION, ATTITUDE]


def feed_in_pieces(framer: StreamFramer, data: bytes, cuts: list[int]) -> list[bytes]:
    out: list[bytes] = []
    last = 0
    for cut in [*sorted(cuts), len(data)]:
        out += framer.feed(data[last:cut])
        last = cut
    return out


def test_nothing_in_nothing_out() -> None:
    framer = StreamFramer()
    assert framer.feed(b"") == [] and framer.pending_bytes == 0 and framer.flush() == []


def test_one_whole_frame_is_one_packet() -> None:
    assert StreamFramer().feed(HEARTBEAT) == [HEARTBEAT]


def test_a_frame_arriving_byte_by_byte_comes_out_once_complete() -> None:
    framer = StreamFramer()
    out = [framer.feed(POSITION[i:i + 1]) for i in range(len(POSITION))]
    assert out[:-1] == [[]] * (len(POSITION) - 1) and out[-1] == [POSITION]


@pytest.mark.parametrize("cut", range(1, len(HEARTBEAT + POSITION)))
def test_two_frames_cut_anywhere_come_out_whole_and_in_order(cut: int) -> None:
    data = HEARTBEAT + POSITION
    assert feed_in_pieces(StreamFramer(), data, [cut]) == [HEARTBEAT, POSITION]


def test_garbage_between_frames_is_handed_out_as_one_packet_per_run() -> None:
    framer = StreamFramer()
    data = b"\x00boot banner\r\n" + HEARTBEAT + b"\x55\xaa" + POSITION + ATTITUDE
    assert framer.feed(data) == [b"\x00boot banner\r\n", HEARTBEAT, b"\x55\xaa", POSITION,
                                 ATTITUDE]
    assert (framer.frames, framer.garbage_runs, framer.garbage_bytes) == (3, 2, 16)


def test_the_codec_decodes_every_frame_and_counts_the_garbage() -> None:
    framer, rx = StreamFramer(), MavlinkCodec(1, 191)
    data = b"noise" + HEARTBEAT + b"\xfd\x03\x00" + POSITION + b"\x01\x02" + ATTITUDE
    names = []
    for packet in feed_in_pieces(framer, data, [3, 17, 40, 41, 90]):
        names += [f.name for f in rx.decode(packet).frames]
    assert names == ["HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"]
    assert rx.bad_counts["garbage"] >= 2  # each run between frames is counted


def test_a_false_start_costs_one_byte_not_the_frame_inside_it() -> None:
    """0xFD 0xFF in noise claims a 267-byte frame: the real frames it overlaps still come out."""
    framer = StreamFramer()
    real = FRAMES * 4  # 12 frames, more than 267 bytes in all
    data = b"\xfd\xff\x00" + b"".join(real)
    out = framer.feed(data)
    assert [p for p in out if p in FRAMES] == real
    assert out[0] == b"\xfd\xff\x00" and framer.garbage_bytes == 3


def test_a_frame_with_a_bad_crc_is_garbage_and_the_next_frame_is_found() -> None:
    broken = bytearray(POSITION)
    broken[-1] ^= 0xFF
    out = StreamFramer().feed(bytes(broken) + ATTITUDE)
    assert out == [bytes(broken), ATTITUDE]
    rx = MavlinkCodec()
    assert rx.decode(out[0]).errors == ("bad_crc",)  # the codec says what it was


def test_signed_frames_pass_whole() -> None:
    signer = MavlinkCodec(1, 1)
    signer.enable_signing(bytes(range(32)), timestamp_10us=1_000_000)
    frames = [signer.encode(d.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)) for _ in range(3)]
    assert all(len(f) == len(HEARTBEAT) + 13 for f in frames)
    assert feed_in_pieces(StreamFramer(), b"".join(frames), [5, 30, 31]) == frames


def test_a_mavlink1_frame_passes_whole_and_the_codec_names_it() -> None:
    v1 = d.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    msg = d.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
    frame_v1 = bytes(msg.pack(v1, force_mavlink1=True))
    assert frame_v1[0] == 0xFE
    out = StreamFramer().feed(frame_v1 + HEARTBEAT)
    assert out == [frame_v1, HEARTBEAT]
    assert MavlinkCodec().decode(out[0]).errors == ("mavlink1",)


def test_a_frame_cut_off_by_the_end_of_the_stream_is_flushed_as_garbage() -> None:
    framer = StreamFramer()
    assert framer.feed(HEARTBEAT + POSITION[:10]) == [HEARTBEAT]
    assert framer.pending_bytes == 10
    assert framer.flush() == [POSITION[:10]] and framer.pending_bytes == 0
    assert MavlinkCodec().decode(POSITION[:10]).errors == ("truncated",)


@given(st.lists(st.tuples(st.binary(max_size=40), st.sampled_from(FRAMES)), max_size=12),
       st.lists(st.integers(min_value=0, max_value=2000), max_size=10))
def test_every_frame_comes_out_exactly_whatever_the_noise_and_the_cuts(
        parts: list[tuple[bytes, bytes]], cuts: list[int]) -> None:
    """Noise never ends in a frame's prefix here (no 0xFD/0xFE), so nothing can swallow a frame."""
    parts = [(noise.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00"), f) for noise, f in parts]
    data = b"".join(noise + frame for noise, frame in parts)
    framer = StreamFramer()
    out = feed_in_pieces(framer, data, [c for c in cuts if c <= len(data)]) + framer.flush()
    assert b"".join(out) == data  # nothing lost, nothing invented
    assert [p for p in out if p in FRAMES] == [frame for _, frame in parts]


@given(st.binary(max_size=3000), st.lists(st.integers(min_value=0, max_value=3000), max_size=20))
def test_random_bytes_never_raise_and_hold_back_at_most_one_frame(
        data: bytes, cuts: list[int]) -> None:
    framer = StreamFramer()
    last = 0
    out: list[bytes] = []
    for cut in [*sorted(c for c in cuts if c <= len(data)), len(data)]:
        out += framer.feed(data[last:cut])
        last = cut
        assert framer.pending_bytes < MAX_FRAME_BYTES
    assert b"".join(out + framer.flush()) == data
