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
