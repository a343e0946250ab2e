"""The fault and attack suite (issue 7): ``pytest -m faults`` selects it; it also runs in CI.

The ``faults`` marker is registered here as well as in pyproject.toml, so the suite stays
self-contained; registering the same marker twice is harmless.
"""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")  # pymavlink's mavutil speaks MAVLink 1 otherwise


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "faults: fault and attack suite (issue 7)")
