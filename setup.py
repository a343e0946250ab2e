"""Packaging beyond pyproject.toml (which holds everything else): the top-level ``configs/``
folder of the repository ships inside the package as ``companion/configs`` (its TOML files and
those of its subfolders, e.g. ``configs/links/``), so ``--config px4_sitl`` and
``extends = "..."`` work after a plain ``pip install``; companion/config_files.py finds them.

pyproject.toml alone cannot add one mapped folder to packages that are found automatically;
here the packages are found as before (a new subpackage needs no listing) plus those folders.
"""

from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
CONFIG_DIRS = [HERE / "configs"] + sorted(
    p for p in (HERE / "configs").rglob("*") if p.is_dir() and p.name != "__pycache__")
CONFIG_PACKAGES = [".".join(("companion", *d.relative_to(HERE).parts)) for d in CONFIG_DIRS]

setup(
    packages=find_packages(include=["companion", "companion.*", "sitl_mock", "sitl_mock.*"])
    + CONFIG_PACKAGES,
    package_dir={"companion.configs": "configs"},
    package_data={name: ["*.toml"] for name in CONFIG_PACKAGES},
)
