"""PX4 SITL tests (issue 12): a real PX4 (SIH quadrotor) per test, in its own network namespace.

``pytest -m px4`` selects them; they are ``integration`` tests too, and the fault cases also
``faults``.  Without PX4 (``$COMPANION_PX4_SITL`` or ``../shared/px4-sitl``) or without
permission to make namespaces, every test here is skipped with a one-line reason, so a user
without PX4 still passes the suite.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.px4.sitl import unavailable_reason

os.environ.setdefault("MAVLINK20", "1")  # pymavlink's mavutil speaks MAVLink 1 otherwise

def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "px4: flies a real PX4 SITL in a private namespace; skipped without PX4")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every test in tests/px4 flies a real PX4: mark it ``px4`` and ``integration``."""
    here = Path(__file__).parent
    for item in items:
        if Path(str(item.fspath)).is_relative_to(here):
            item.add_marker(pytest.mark.px4)
            item.add_marker(pytest.mark.integration)


@pytest.fixture(scope="session", autouse=True)
def _px4_or_skip() -> None:
    """Skip every test here (one line, probed once) when PX4 SITL cannot run on this machine.

    Session scope: it must come before the module-scoped flights the tests share."""
    reason = unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
