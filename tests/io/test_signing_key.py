"""Signing key files: formats, permission check, no key in messages."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from companion.io.signing_key import SigningKeyError, key_from_bytes, load_signing_key

RAW = bytes(range(32))


@pytest.mark.parametrize(
    ("content", "key"),
    [
        (RAW, RAW),
        (RAW.hex().encode() + b"\n", RAW),
        (b"my passphrase\n", hashlib.sha256(b"my passphrase").digest()),
    ],
)
def test_key_formats(content: bytes, key: bytes) -> None:
    assert key_from_bytes(content) == key


def test_private_file_is_read(tmp_path: Path) -> None:
    path = tmp_path / "key"
    path.write_bytes(RAW)
    path.chmod(0o600)
    assert load_signing_key(path) == RAW


def test_file_readable_by_others_is_refused_without_leaking_the_key(tmp_path: Path) -> None:
    path = tmp_path / "key"
    path.write_bytes(RAW.hex().encode())
    path.chmod(0o644)
    with pytest.raises(SigningKeyError) as info:
        load_signing_key(path)
    assert "chmod 600" in str(info.value) and RAW.hex() not in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("content", [b"", b"  \n"])
def test_empty_key_is_refused(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    path.chmod(0o600)
    with pytest.raises(SigningKeyError):
        load_signing_key(path)


def test_missing_file_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError) as info:
        load_signing_key(tmp_path / "nope")
    assert "\n" not in str(info.value)
