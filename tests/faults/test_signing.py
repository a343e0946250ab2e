"""sitl_mock.signing and the signing codec, sans-I/O: literal frames in, verdicts out."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.codec import Decoder, Encoder
from sitl_mock.signing import (
    BAD_SIGNATURE,
    NEW_STREAM_WINDOW_10US,
    REPLAYED,
    UNSIGNED,
    SigningKeyError,
    Verifier,
    key_from_bytes,
    load_key,
)

pytestmark = pytest.mark.faults

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
T0 = 3_000_000_000_000  # 10 us units since 2015: about 2024


def _ping(seq: int = 0) -> object:
    return mavlink.MAVLink_ping_message(1000, seq, 0, 0)


def _signed(key: bytes, ts: int, sysid: int = 255, seq: int = 0) -> bytes:
    enc = Encoder(sysid, 190)
    enc.enable_signing(key, link_id=0, timestamp_10us=ts)
    return enc.encode(_ping(seq))


def test_unsigned_frame_is_refused_when_signing_required() -> None:
    assert Verifier(KEY, T0).check(Encoder(255, 190).encode(_ping())) == UNSIGNED


def test_frame_signed_with_the_key_is_accepted_once() -> None:
    v = Verifier(KEY, T0)
    frame = _signed(KEY, T0)
    assert v.check(frame) is None
    assert v.check(frame) == REPLAYED


def test_frame_signed_with_another_key_is_a_bad_signature() -> None:
    assert Verifier(KEY, T0).check(_signed(OTHER_KEY, T0)) == BAD_SIGNATURE


@pytest.mark.parametrize("delta, verdict", [(1, None), (0, REPLAYED), (-5, REPLAYED)])
def test_timestamp_must_increase_per_stream(delta: int, verdict: str | None) -> None:
    v = Verifier(KEY, T0)
    assert v.check(_signed(KEY, T0 + 100)) is None
    assert v.check(_signed(KEY, T0 + 100 + delta, seq=1)) == verdict


def test_streams_are_separate_per_system() -> None:
    v = Verifier(KEY, T0)
    assert v.check(_signed(KEY, T0 + 100, sysid=255)) is None
    assert v.check(_signed(KEY, T0 + 50, sysid=254)) is None  # another stream


def test_new_stream_more_than_a_minute_old_is_replayed() -> None:
    v = Verifier(KEY, T0)
    assert v.check(_signed(KEY, T0 - NEW_STREAM_WINDOW_10US - 1)) == REPLAYED
    assert v.check(_signed(KEY, T0 - NEW_STREAM_WINDOW_10US + 1, seq=1)) is None


def test_forged_frame_from_the_future_does_not_lock_out_the_key_holder() -> None:
    v = Verifier(KEY, T0)
    assert v.check(_signed(OTHER_KEY, T0 + 10**12)) == BAD_SIGNATURE
    assert v.check(_signed(KEY, T0 + 1)) is None


def test_decoder_counts_refusals_by_kind_and_passes_good_frames() -> None:
    d = Decoder(Verifier(KEY, T0))
    good = _signed(KEY, T0 + 1)
    datagrams = [Encoder(255, 190).encode(_ping()), _signed(OTHER_KEY, T0 + 2), good, good]
    msgs = [m for dg in datagrams for m in d.decode_datagram(dg)]
    assert [m.get_type() for m in msgs] == ["PING"]
    c = d.counters
    assert (c.ok, c.unsigned, c.bad_signature, c.replayed, c.garbage) == (1, 1, 1, 1, 0)


def test_encoder_signs_every_frame_with_increasing_timestamps() -> None:
    """pymavlink signs (inside Encoder), our Verifier checks: the two agree on the format."""
    enc = Encoder(1, 1)
    enc.enable_signing(KEY, link_id=1, timestamp_10us=T0)
    frames = [enc.encode(_ping(i)) for i in range(3)]
    v = Verifier(KEY, T0)
    assert all(f[2] & 0x01 and f[-13] == 1 for f in frames)
    assert [v.check(f) for f in frames] == [None, None, None]


@pytest.mark.parametrize("content", [KEY, KEY.hex().encode(), KEY.hex().encode() + b"\n"])
def test_key_file_raw_or_hex(content: bytes) -> None:
    assert key_from_bytes(content) == KEY


def test_key_file_readable_by_others_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "key"
    path.write_bytes(KEY)
    os.chmod(path, 0o644)
    with pytest.raises(SigningKeyError) as err:
        load_key(path)
    assert "chmod 600" in str(err.value) and KEY.hex() not in str(err.value)
    os.chmod(path, stat.S_IRUSR | stat.S_IWUSR)
    assert load_key(path) == KEY


def test_missing_or_empty_key_file_is_a_key_error(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError):
        load_key(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    os.chmod(empty, 0o600)
    with pytest.raises(SigningKeyError):
        load_key(empty)


def test_verifier_repr_does_not_show_the_key() -> None:
    assert KEY.hex() not in repr(Verifier(KEY)) and str(KEY) not in repr(Verifier(KEY))
