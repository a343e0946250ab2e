"""What config files are made of: the field spec and the one error (companion/config.py).

``_spec`` declares a config field (its range, choices, length, default) for the loader in
companion/config.py, which checks every value against it; ``ConfigError`` is what a bad file
raises.  A module of its own so that the section dataclasses can live in more than one module.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any

Vec3 = tuple[float, float, float]


class ConfigError(ValueError):
    """A configuration file is invalid; the message names the file and the key."""


def _spec(*, positive: bool = False, nonneg: bool = False, choices: tuple[str, ...] = (),
          length: int | None = None, default: Any = None, required: bool = True) -> Any:
    meta = {"positive": positive, "nonneg": nonneg, "choices": choices, "length": length,
            "required": required}
    if required:
        return field(metadata=meta)
    return field(default=default, metadata=meta)
