"""Tests run from the repository root, whatever directory pytest was started in."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.chdir(ROOT)

# Hypothesis' per-example deadline measures wall time: on a loaded 2-core machine it fails tests
# for being slow, which a test here must never do.
from hypothesis import settings  # noqa: E402

settings.register_profile("companion", deadline=None)
settings.load_profile("companion")


def pytest_collection_modifyitems(config, items):  # noqa: ANN001
    """With pytest-xdist's ``--dist loadgroup``: a file's tests stay on one worker (they share
    module-scoped flights), and every real PX4 runs on the same worker, one at a time."""
    import pytest

    here = Path(__file__).parent
    for item in items:
        path = Path(str(item.fspath))
        group = "px4" if path.is_relative_to(here / "px4") else str(path.relative_to(here))
        item.add_marker(pytest.mark.xdist_group(group))
