"""What the package declares: its runtime dependencies are what it imports, one version, a
licence file, ``--version`` on both commands, ``--log-level`` on ``companion``."""

from __future__ import annotations

import ast
import logging
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import companion
from companion.cli import main

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
IMPORT_NAME = {"pyserial": "serial", "pyserial-asyncio-fast": "serial_asyncio_fast"}


def _dist(req: str) -> str:
    for sep in "<>=!~[; ":
        req = req.split(sep)[0]
    return req.strip().lower()


def _third_party_imports(package: str) -> set[str]:
    """Top-level modules imported anywhere in ``package`` (function-level imports included)
    that are neither standard library nor the project's own packages."""
    found: set[str] = set()
    for path in (ROOT / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"companion", "sitl_mock", "__future__"}


def test_runtime_dependencies_are_exactly_what_the_package_imports():
    """A runtime dependency nobody imports (mavsdk, used by one test) costs every user an
    install; an import that is no dependency breaks a plain ``pip install``."""
    runtime = {IMPORT_NAME.get(_dist(r), _dist(r)) for r in PYPROJECT["project"]["dependencies"]}
    extras = {IMPORT_NAME.get(_dist(r), _dist(r))
              for reqs in PYPROJECT["project"]["optional-dependencies"].values() for r in reqs}
    imported = _third_party_imports("companion") | _third_party_imports("sitl_mock")
    assert runtime - imported == set(), "declared but never imported by the package"
    assert imported - runtime - extras == set(), "imported but declared nowhere"
    assert "mavsdk" not in runtime
    assert any(_dist(r) == "mavsdk" for r in PYPROJECT["project"]["optional-dependencies"]["test"])


def test_the_version_is_stated_once_and_both_commands_print_it():
    assert "version" not in PYPROJECT["project"]
    assert PYPROJECT["project"]["dynamic"] == ["version"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "companion.__version__"}
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for module, prog in (("companion", "companion"), ("sitl_mock", "sitl-mock")):
        proc = subprocess.run([sys.executable, "-m", module, "--version"], capture_output=True,
                              text=True, timeout=60, env=env)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip().startswith(f"{prog} "), proc.stdout
    # sitl-mock reads the installed distribution's metadata (it imports nothing from companion)
    assert proc.stdout.split()[1] in (companion.__version__, "(not installed)")


def test_the_licence_file_is_mit_as_declared():
    assert PYPROJECT["project"]["license"] == "MIT"
    assert PYPROJECT["project"]["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "the companion authors" in text


@pytest.fixture
def companion_logger():
    logger = logging.getLogger("companion")
    level, handlers = logger.level, list(logger.handlers)
    yield logging.getLogger("companion.recorder")
    logger.setLevel(level)
    logger.handlers[:] = handlers


def test_log_level_sets_the_level_of_our_loggers(companion_logger, capsys, tmp_path):
    missing = str(tmp_path / "none.tlog")
    main(["--log-level", "error", "link-budget", missing])
    capsys.readouterr()
    companion_logger.warning("a warning")
    companion_logger.error("an error")
    err = capsys.readouterr().err
    assert "an error" in err and "a warning" not in err
    main(["--log-level", "DEBUG", "link-budget", missing])
    capsys.readouterr()
    companion_logger.debug("a detail")
    err = capsys.readouterr().err
    assert err.count("a detail") == 1  # one handler, however often main() ran
    assert err.startswith("companion DEBUG companion.recorder: a detail")


def test_a_bad_log_level_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--log-level", "loud", "link-budget", "x.tlog"])
    assert exc.value.code == 2
    assert "--log-level" in capsys.readouterr().err
