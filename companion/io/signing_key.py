"""Read a MAVLink 2 signing key file, refusing files others can read.

Why here (the I/O edge) and not in ``link``: the codec takes the 32 key bytes; reading
and checking a file is I/O. Accepted contents, as MAVLink tools produce them:

* exactly 32 raw bytes;
* 64 hexadecimal characters (optionally followed by a newline);
* anything else is treated as a passphrase and hashed with SHA-256, as MAVProxy's
  ``signing setup PASSPHRASE`` and QGroundControl do.

The key itself never appears in an exception message or a log line.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

KEY_LEN = 32  # bytes


class SigningKeyError(ValueError):
    """The key file is missing, unreadable, empty or readable by others (one line)."""


def key_from_bytes(content: bytes) -> bytes:
    """Interpret key file contents (raw, hex or passphrase) as 32 key bytes."""
    if len(content) == KEY_LEN:
        return bytes(content)
    text = content.strip()
    if not text:
        raise SigningKeyError("signing key file is empty")
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()


def load_signing_key(path: str | Path, *, allow_shared: bool = False) -> bytes:
    """Read the key at ``path``; refuse it if group or others may read it (like ssh)."""
    p = Path(path)
    try:
        info = p.stat()
        if not stat.S_ISREG(info.st_mode):
            raise SigningKeyError(f"signing key {p} is not a regular file")
        if not allow_shared and info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SigningKeyError(
                f"signing key {p} is accessible by others (mode {stat.S_IMODE(info.st_mode):o}); "
                "run: chmod 600 " + os.fspath(p)
            )
        content = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key {p}: {exc.strerror}") from None
    return key_from_bytes(content)
