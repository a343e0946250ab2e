"""The wheel, installed (not editable) into a fresh virtual environment, flies ``companion demo``
from an empty folder: the configs ship inside the package and the installed copy is the one
that runs.

Built with ``pip wheel`` from a copy of the files a release holds (so nothing is left in the
work tree and no stale build/ folder leaks in); the fresh venv reaches the dependencies already
installed here through a ``.pth`` line (no download, and the editable install's own ``.pth``
hooks are not run: a path line in a ``.pth`` adds a folder, it does not process that folder's
``.pth`` files), and the wheel goes in with ``--no-deps --no-index``.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

import companion

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
RELEASE_FILES = ("pyproject.toml", "setup.py", "README.md", "LICENSE", "companion", "sitl_mock",
                 "configs")
PROBE = "zz_probe/link_probe"  # a config in a subfolder, added to the copy: recursion + extends


def _clean_env() -> dict[str, str]:
    """This environment without PYTHONPATH: the repository must not be importable."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def _run(cmd: list[str], cwd: Path, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout_s,
                          env=_clean_env())
    assert proc.returncode == 0, f"{cmd}: rc {proc.returncode}\n{proc.stdout[-2000:]}\n" \
                                 f"{proc.stderr[-3000:]}"
    return proc


def _build_wheel(tmp: Path) -> Path:
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "flights")
    for name in RELEASE_FILES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
        else:
            shutil.copy2(ROOT / name, src / name)
    (src / "configs" / "zz_probe").mkdir()
    (src / "configs" / f"{PROBE}.toml").write_text(
        '# a probe of the packaging test\nextends = "../mock_case2.toml"\n'
        "[gains]\nk_r = 6.5  # the paper's k_r, 1/s\n")
    out = tmp / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
         cwd=tmp)
    wheels = list(out.glob("companion-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def _fresh_venv(tmp: Path) -> tuple[Path, Path]:
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp)
    python = venv / "bin" / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path("
                                            "'purelib'))"], cwd=tmp).stdout.strip())
    here = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib"), *site.getsitepackages()}
    (purelib / "_deps_of_the_test_env.pth").write_text(
        "\n".join(sorted(p for p in here if Path(p).is_dir())) + "\n")
    return python, purelib


def test_the_installed_wheel_flies_the_demo_from_an_empty_folder(tmp_path: Path) -> None:
    wheel = _build_wheel(tmp_path)
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        metadata = zf.read(f"companion-{companion.__version__}.dist-info/METADATA").decode()
    repo_configs = {p.relative_to(ROOT / "configs").as_posix()
                    for p in (ROOT / "configs").rglob("*.toml")}
    shipped = {n.removeprefix("companion/configs/") for n in names
               if n.startswith("companion/configs/")}
    assert shipped == repo_configs | {f"{PROBE}.toml"}
    assert f"companion-{companion.__version__}.dist-info/licenses/LICENSE" in names
    headers = metadata.split("\n\n")[0].splitlines()
    assert "License-Expression: MIT" in headers
    mavsdk = [h for h in headers if h.startswith("Requires-Dist: mavsdk")]
    assert mavsdk and all('extra == "test"' in h for h in mavsdk)  # for the tests only

    python, purelib = _fresh_venv(tmp_path)
    _run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
          "--ignore-installed", str(wheel)], cwd=tmp_path)
    bin_dir = python.parent
    empty = tmp_path / "elsewhere"
    empty.mkdir()

    where = json.loads(_run([str(python), "-c", (
        "import json, companion, sitl_mock\n"
        "from companion.config import load_config\n"
        "from companion.config_files import shipped_dir\n"
        "from companion.cli import DEFAULT_FLIGHT_CONFIG\n"
        "from companion.identify.command import DEFAULT_BASE\n"
        f"cfg = load_config({PROBE!r})\n"
        "print(json.dumps([cfg.gains.k_r, companion.__file__, sitl_mock.__file__,"
        " str(shipped_dir()), cfg.source, load_config('px4_sitl').source,"
        " load_config(DEFAULT_FLIGHT_CONFIG).source, load_config(DEFAULT_BASE).source]))")],
        cwd=empty).stdout)
    assert where[0] == 6.5  # the probe's own value over its base's (extends across folders)
    for path in where[1:]:  # run's and identify's defaults included
        assert Path(path).resolve().is_relative_to(purelib.resolve()), where

    for script in ("companion", "sitl-mock"):
        out = _run([str(bin_dir / script), "--version"], cwd=empty).stdout
        assert out.split() == [script, companion.__version__]

    # real time (speed 1): a faster mock on a loaded machine tests the machine, not the package
    demo = subprocess.run([str(bin_dir / "companion"), "demo", "--duration", "2", "--json",
                           "--quiet"], cwd=empty, capture_output=True, text=True, timeout=300,
                          env=_clean_env())
    summary = json.loads(demo.stdout) if demo.stdout.startswith("{") else {}
    assert demo.returncode == 0, (summary.get("reason"), demo.stderr[-3000:])
    assert summary["landed"] is True
    tlog, truth = empty / summary["tlog"], empty / summary["truth"]
    assert tlog.resolve().is_relative_to(empty.resolve()) and tlog.stat().st_size > 0
    assert truth.resolve().is_relative_to(empty.resolve()) and truth.stat().st_size > 0
    start = next(rec for rec in map(json.loads, (empty / summary["sidecar"]).read_text()
                                    .splitlines()) if rec.get("kind") == "flight_start")
    assert Path(start["config_source"]).resolve() == (
        purelib / "companion" / "configs" / "mock_case2.toml").resolve()
    assert not (purelib / "flights").exists()
