"""Codec: literal bytes in, frames and counted defects out; never raises."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.link.codec import BAD_KINDS, MavlinkCodec
from companion.link.codec import dialect as d

KEY = bytes(range(32))


def heartbeat() -> object:
    return d.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)


def test_empty_datagram_is_counted_bad() -> None:
    codec = MavlinkCodec()
    result = codec.decode(b"")
    assert result.frames == () and result.errors == ("empty",)
    assert codec.datagrams_bad == 1


def test_heartbeat_round_trip_keeps_ids_and_exact_bytes() -> None:
    tx, rx = MavlinkCodec(7, 191), MavlinkCodec(1, 1)
    frame = tx.encode(heartbeat())
    assert frame[0] == 0xFD and len(frame) == 12 + 9 - 0  # 9-byte payload, 12 bytes framing
    result = rx.decode(frame)
    assert result.errors == ()
    (got,) = result.frames
    assert (got.sysid, got.compid, got.msgid, got.seq) == (7, 191, 0, 0)
    assert got.frame == frame
    assert got.name == "HEARTBEAT" and got.msg.type == 18


def test_set_attitude_target_frame_is_51_bytes() -> None:
    msg = d.MAVLink_set_attitude_target_message(1234, 1, 1, 128, [1, 0, 0, 0], 0.1, -0.2, 0.3, 0.5)
    assert len(MavlinkCodec().encode(msg)) == 51


def test_encode_matches_pymavlink_pack_including_trailing_zero_truncation() -> None:
    msg = d.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    ref = d.MAVLink(None, srcSystem=1, srcComponent=191)
    assert MavlinkCodec(1, 191).encode(msg) == msg.pack(ref)


def test_codec_owns_sequence_number_and_wraps_at_256() -> None:
    codec = MavlinkCodec()
    seqs = [codec.encode(heartbeat())[4] for _ in range(258)]
    assert seqs[:3] == [0, 1, 2] and seqs[255] == 255 and seqs[256:] == [0, 1]
    assert codec.frames_sent == 258


def test_several_frames_and_garbage_in_one_datagram() -> None:
    tx, rx = MavlinkCodec(), MavlinkCodec()
    a, b = tx.encode(heartbeat()), tx.encode(heartbeat())
    result = rx.decode(b"\x00\x01junk" + a + b"zz" + b)
    assert [f.seq for f in result.frames] == [0, 1]
    assert result.errors == ("garbage", "garbage")


def _valid_frame_with_payload(msgid_cls: type, payload: bytes, msgid: int) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 1, 1, msgid & 0xFFFF, msgid >> 16)
    crc = d.x25crc(header[1:] + payload)
    crc.accumulate(bytes((msgid_cls.crc_extra,)))
    return header + payload + struct.pack("<H", crc.crc)


def _bad_inputs() -> list[tuple[str, bytes]]:
    tx = MavlinkCodec(1, 1)
    good = tx.encode(heartbeat())
    flipped = bytearray(good)
    flipped[12] ^= 0x55
    bad_flags = bytearray(good)
    bad_flags[2] = 0x02
    v1 = heartbeat().pack(d.MAVLink(None, 1, 1), force_mavlink1=True)
    unknown = struct.pack("<BBBBBBBHB", 0xFD, 1, 0, 0, 0, 1, 1, 0xBEEF, 0x7F) + b"\x01\x00\x00"
    nan_lpn = tx.encode(d.MAVLink_local_position_ned_message(5, float("nan"), 0, 0, 0, 0, 0))
    inf_att = tx.encode(d.MAVLink_attitude_quaternion_message(5, 1, 0, 0, 0, float("inf"), 0, 0))
    return [
        ("garbage", b"hello world"),
        ("truncated", good[:-1]),
        ("truncated", good[:5]),
        ("bad_crc", bytes(flipped)),
        ("bad_header", bytes(bad_flags)),
        ("mavlink1", v1),
        ("unknown_msgid", unknown),
        ("oversized", good * 1000),
        ("non_finite", nan_lpn),
        ("non_finite", inf_att),
    ]


@pytest.mark.parametrize(("kind", "data"), _bad_inputs(), ids=lambda v: v if isinstance(v, str) else "")
def test_each_bad_input_is_counted_by_kind_and_yields_no_frame(kind: str, data: bytes) -> None:
    codec = MavlinkCodec()
    result = codec.decode(data)
    assert result.frames == ()
    assert kind in result.errors
    assert codec.bad_counts[kind] >= 1
    assert codec.datagrams_bad == 1
    assert set(codec.bad_counts) == set(BAD_KINDS)


def test_unknown_extension_bytes_are_ignored_as_mavlink2_requires() -> None:
    """A newer sender may append extension fields this dialect lacks; CRC still checks."""
    base = d.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3).pack(d.MAVLink(None, 1, 1))[10:19]
    frame = _valid_frame_with_payload(d.MAVLink_heartbeat_message, base + b"\x07\x07", 0)
    result = MavlinkCodec().decode(frame)
    assert result.errors == () and result.frames[0].msg.autopilot == 12


def test_nan_in_a_field_that_may_be_nan_is_passed_on() -> None:
    """COMMAND_LONG uses NaN for 'unused' parameters; that frame is valid."""
    tx, rx = MavlinkCodec(), MavlinkCodec()
    msg = d.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, float("nan"), 0, 0, 0, 0)
    assert len(rx.decode(tx.encode(msg)).frames) == 1


def test_signed_frames_are_checked_and_unsigned_rejected_when_required() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    tx.enable_signing(KEY, timestamp_10us=1000)
    rx.enable_signing(KEY, timestamp_10us=0, require_signed=True)
    signed = tx.encode(heartbeat())
    assert len(signed) == 12 + 9 + 13
    ok = rx.decode(signed)
    assert ok.errors == () and ok.frames[0].signed
    assert rx.decode(signed).errors == ("bad_signature",)  # replay: same timestamp
    assert rx.decode(MavlinkCodec(1, 1).encode(heartbeat())).errors == ("unsigned",)
    forger = MavlinkCodec(1, 1)
    forger.enable_signing(bytes(32), timestamp_10us=10**9)
    assert rx.decode(forger.encode(heartbeat())).errors == ("bad_signature",)


def test_signing_key_must_be_32_bytes() -> None:
    with pytest.raises(ValueError):
        MavlinkCodec().enable_signing(b"short", timestamp_10us=0)


@settings(max_examples=300, deadline=None, database=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise_and_are_counted(data: bytes) -> None:
    codec = MavlinkCodec()
    result = codec.decode(data)
    if not result.frames:
        assert result.errors and codec.datagrams_bad == 1
    assert sum(codec.bad_counts.values()) == len(result.errors)


def _reference_frames() -> list[bytes]:
    tx = MavlinkCodec(1, 1)
    return [
        tx.encode(heartbeat()),
        tx.encode(d.MAVLink_local_position_ned_message(1000, 1.5, -2.0, -3.0, 0.1, 0.2, 0.3)),
        tx.encode(d.MAVLink_attitude_quaternion_message(1000, 1, 0, 0, 0, 0.1, 0.2, 0.3)),
        tx.encode(d.MAVLink_set_attitude_target_message(9, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5)),
    ]


mutation = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 200), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.integers(0, 200), st.just(0)),
    st.tuples(st.just("insert"), st.integers(0, 200), st.integers(0, 255)),
    st.tuples(st.just("delete"), st.integers(0, 200), st.just(0)),
)


@settings(max_examples=400, deadline=None, database=None)
@given(st.sampled_from(_reference_frames()), st.lists(mutation, min_size=1, max_size=4))
def test_mutated_frames_never_raise_and_damage_is_always_counted(frame: bytes, muts: list) -> None:
    data = bytearray(frame)
    for op, pos, val in muts:
        pos = pos % (len(data) + 1)
        if op == "flip" and pos < len(data):
            data[pos] ^= val
        elif op == "cut":
            del data[pos:]
        elif op == "insert":
            data.insert(pos, val)
        elif op == "delete" and pos < len(data):
            del data[pos]
    codec = MavlinkCodec()
    result = codec.decode(bytes(data))
    if bytes(data) == frame:
        assert result.errors == () and result.frames[0].frame == frame
    else:  # every change is caught (CRC, length or framing) and the datagram counted
        assert result.errors
        assert codec.datagrams_bad == 1
