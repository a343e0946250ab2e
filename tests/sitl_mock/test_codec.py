"""The sans-I/O codec: literal bytes in, messages and counters out; it never raises on input."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Decoder, Encoder

# HEARTBEAT from 1/1, seq 0: QUADROTOR, PX4, CUSTOM_MODE_ENABLED, AUTO.LOITER, STANDBY, v3.
HEARTBEAT_HOLD = bytes.fromhex("fd09000000010100000000000403020c010303b893")
# PING request from 255/190, seq 0, time_usec 1000, seq 7, target 0/0 (zero-trimmed payload).
PING_REQUEST = bytes.fromhex("fd09000000ffbe040000e803000000000000073ed6")


def test_empty_datagram_gives_nothing_and_counts_nothing() -> None:
    d = Decoder()
    assert d.decode_datagram(b"") == []
    assert all(v == 0 for v in d.counters.as_dict().values())


def test_encoder_produces_the_literal_heartbeat() -> None:
    hb = mavlink.MAVLink_heartbeat_message(2, 12, 1, (3 << 24) | (4 << 16), 3, 3)
    assert Encoder(1, 1).encode(hb) == HEARTBEAT_HOLD


def test_encoder_owns_and_advances_the_sequence_number() -> None:
    enc = Encoder(1, 1)
    frames = [enc.encode(mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3)) for _ in range(300)]
    assert [f[4] for f in frames[:3]] == [0, 1, 2]
    assert frames[256][4] == 0  # wraps at 256


def test_decoder_reads_literal_ping() -> None:
    d = Decoder()
    (msg,) = d.decode_datagram(PING_REQUEST)
    assert msg.get_type() == "PING" and msg.seq == 7 and msg.time_usec == 1000
    assert msg.get_srcSystem() == 255 and msg.get_srcComponent() == 190
    assert d.counters.ok == 1


def test_two_frames_in_one_datagram_are_both_decoded() -> None:
    d = Decoder()
    assert len(d.decode_datagram(PING_REQUEST + HEARTBEAT_HOLD)) == 2


def _flip_crc(frame: bytes) -> bytes:
    return frame[:-1] + bytes([frame[-1] ^ 0xFF])


def test_bad_crc_is_counted_not_decoded() -> None:
    d = Decoder()
    assert d.decode_datagram(_flip_crc(PING_REQUEST)) == []
    assert d.counters.bad_crc == 1 and d.counters.ok == 0


def test_truncated_frame_is_counted() -> None:
    d = Decoder()
    assert d.decode_datagram(PING_REQUEST[:15]) == []
    assert d.counters.truncated == 1


def test_unknown_message_id_is_counted() -> None:
    frame = bytearray(PING_REQUEST)
    frame[7:10] = (0xFFFFFF).to_bytes(3, "little")
    d = Decoder()
    assert d.decode_datagram(bytes(frame)) == []
    assert d.counters.unknown_id == 1


def test_mavlink1_frame_is_counted_and_ignored() -> None:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    v1 = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav, force_mavlink1=True))
    assert v1[0] == 0xFE
    d = Decoder()
    assert d.decode_datagram(v1) == []
    assert d.counters.mavlink1 == 1


def test_garbage_is_counted_and_a_good_frame_after_it_still_decodes() -> None:
    d = Decoder()
    msgs = d.decode_datagram(b"hello world" + PING_REQUEST)
    assert [m.get_type() for m in msgs] == ["PING"]
    assert d.counters.garbage == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_raise(data: bytes) -> None:
    Decoder().decode_datagram(data)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, len(PING_REQUEST) - 1), st.integers(0, 7), st.integers(1, 21))
def test_mutated_frames_never_raise_and_are_counted(pos: int, bit: int, cut: int) -> None:
    frame = bytearray(PING_REQUEST)
    frame[pos] ^= 1 << bit
    d = Decoder()
    d.decode_datagram(bytes(frame)[:cut])
    assert sum(d.counters.as_dict().values()) >= 1
