"""A ``--config`` argument: a file, or the name of a shipped config found from any folder."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

import companion.config_files as config_files
from companion.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]


def _values(cfg):
    """The config without its source (the file it came from)."""
    return dataclasses.replace(cfg, source="")


@pytest.mark.parametrize("arg", ["mock_case2", "mock_case2.toml", "configs/mock_case2.toml"])
def test_a_shipped_config_is_found_by_name_from_another_folder(arg, tmp_path, monkeypatch):
    expected = load_config(ROOT / "configs" / "mock_case2.toml")
    monkeypatch.chdir(tmp_path)
    cfg = load_config(arg)
    assert _values(cfg) == _values(expected)
    assert Path(cfg.source).resolve() == (config_files.shipped_dir() / "mock_case2.toml").resolve()


def test_a_shipped_config_that_extends_another_works_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert "extends" in (config_files.shipped_dir() / "px4_sitl.toml").read_text()
    assert _values(load_config("px4_sitl")) == _values(load_config(ROOT / "configs/px4_sitl.toml"))


def test_an_existing_file_wins_over_the_shipped_name(tmp_path, monkeypatch):
    text = (ROOT / "configs" / "mock_case2.toml").read_text()
    assert "k_r = 12.0" in text
    (tmp_path / "mock_case2.toml").write_text(text.replace("k_r = 12.0", "k_r = 7.0"))
    monkeypatch.chdir(tmp_path)
    assert load_config("mock_case2.toml").gains.k_r == 7.0
    assert load_config("mock_case2").gains.k_r == 12.0  # no such file: the shipped one


def test_configs_in_subfolders_are_named_with_their_folder(tmp_path, monkeypatch):
    shipped = tmp_path / "shipped"
    (shipped / "links").mkdir(parents=True)
    (shipped / "base.toml").write_text((ROOT / "configs" / "mock_case2.toml").read_text())
    (shipped / "links" / "slow.toml").write_text('extends = "../base.toml"\n[gains]\nk_r = 6.0\n')
    monkeypatch.setattr(config_files, "shipped_dir", lambda: shipped)
    monkeypatch.chdir(tmp_path)
    assert config_files.shipped_names() == ["base", "links/slow"]
    assert load_config("links/slow").gains.k_r == 6.0
    assert load_config("links/slow.toml").gains.k_r == 6.0


def test_an_unknown_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError) as err:
        load_config("no_such_config")
    msg = str(err.value)
    assert "no_such_config" in msg and "cannot read" in msg
    for name in ("mock_case2", "px4_sitl", "paper_case2"):
        assert name in msg
    assert "\n" not in msg


def test_every_shipped_name_loads_as_what_it_is():
    """Flight configs load as companion configs, mock configs (sitl-mock's) as mock configs, and
    the rest are bases another shipped config extends (an identified vehicle profile)."""
    import tomllib

    from companion.linkemu.profile import load_profile
    from sitl_mock.config import load_config as load_mock_config

    names = config_files.shipped_names()
    assert {"mock_case2", "px4_sitl", "mock", "mock_px4sih"} <= set(names)
    extended = set()
    for name in names:
        path = config_files.resolve_config(name)
        base = tomllib.loads(path.read_text()).get("extends")
        if base:
            extended.add((path.parent / base).resolve())
    as_mock, bases = set(), set()
    for name in names:
        try:
            load_config(name)
            continue
        except ConfigError:
            pass
        path = config_files.resolve_config(name)
        if name.startswith("links/"):  # a radio profile of companion link-emulator
            load_profile(str(path))
            continue
        try:
            load_mock_config(path)
            as_mock.add(name)
        except ValueError:
            assert path.resolve() in extended, f"{name}: neither config nor a base"
            bases.add(name)
    assert {"mock", "mock_px4sih"} <= as_mock and "mock_case2" not in as_mock
    assert "px4_sih_profile" in bases


def test_the_cli_names_an_unknown_config_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "companion", "simulate", "--config", "nope",
                           "--json"], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "nope" in lines[0] and "mock_case2" in lines[0]


def test_demo_takes_the_mock_config_by_name(tmp_path, monkeypatch, capsys):
    """--mock-config takes a shipped name: an unknown one is refused before any process starts,
    with the names it could be."""
    from companion.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--mock-config", "no_such_mock", "--duration", "1"]) == 2
    assert "mock_px4sih" in capsys.readouterr().err
