"""Shared fixtures: the robots are loaded once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjforce.world.model import EXAMPLE_ROBOTS, Robot, load_robot


@pytest.fixture(scope="session")
def paper() -> Robot:
    return load_robot("paper")


@pytest.fixture(scope="session", params=["paper", *EXAMPLE_ROBOTS])
def any_robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


_LOG = Path("MUJOCO_LOG.TXT")  # MuJoCo's default log, in the directory the tests run from
_LOG_BEFORE = _LOG.exists()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the session if anything in it made MuJoCo write its log file (issue 10)."""
    if not _LOG_BEFORE and _LOG.exists():
        print(f"\nerror: the tests left {_LOG.absolute()}: a MuJoCo warning bypassed mjforce's handler")
        session.exitstatus = 1
