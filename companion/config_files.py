"""The shipped TOML configs and how a ``--config`` argument names one.

The repository keeps them in its top-level ``configs/`` folder (the README and docs point there);
an installed package carries the same files as the package data ``companion/configs`` (setup.py
maps the folder).  Either way one folder holds them all, so ``extends = "other.toml"`` (relative
to the file) finds its base in an installed copy as in a checkout.

A ``--config`` argument is a path if such a file exists, else the name of a shipped config:
``px4_sitl``, ``px4_sitl.toml``, ``links/sik57600``, or the README's ``configs/px4_sitl.toml``
typed in another folder.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from companion.config import ConfigError

SUFFIX = ".toml"


def shipped_dir() -> Path:
    """The folder of the shipped configs: the package data of an installed copy, else the
    ``configs/`` folder beside the package in a source checkout (or an editable install)."""
    installed = files("companion") / "configs"
    if isinstance(installed, Path) and installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[1] / "configs"


def shipped_names() -> list[str]:
    """Names of the shipped configs, ``links/sik57600`` style (posix, no suffix), sorted."""
    root = shipped_dir()
    return sorted(p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*" + SUFFIX))


def config_path(name: str) -> Path:
    """The file of the shipped config ``name`` (``mock_case2`` or ``mock_case2.toml``); the file
    may not exist (``resolve_config`` says so)."""
    name = name.removesuffix(SUFFIX)
    return shipped_dir() / f"{name}{SUFFIX}"


def resolve_config(arg: str | Path) -> Path:
    """The config file ``arg`` means: an existing file, else the shipped config of that name.

    Raises ``ConfigError`` (one line, listing the shipped names) when it is neither.
    """
    path = Path(arg)
    if path.is_file():
        return path
    name = path.as_posix()
    if not path.is_absolute() and ".." not in path.parts:
        for candidate in (name, name.removeprefix("configs/")):
            shipped = config_path(candidate)
            if shipped.is_file():
                return shipped
    if path.exists():
        return path  # a folder or the like: reading it names the problem
    names = ", ".join(shipped_names()) or "none found"
    raise ConfigError(f"{arg}: cannot read config (no such file, and no shipped config of that "
                      f"name; shipped: {names})")
