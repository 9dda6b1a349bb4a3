"""Shared fixtures: the robots are loaded once per test session."""

from __future__ import annotations

import pytest

from mjforce.model import EXAMPLE_ROBOTS, Robot, load_robot


@pytest.fixture(scope="session")
def paper() -> Robot:
    return load_robot("paper")


@pytest.fixture(scope="session", params=["paper", *EXAMPLE_ROBOTS])
def any_robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)
