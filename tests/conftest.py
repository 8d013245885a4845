"""Shared fixtures: the UR5 model is loaded once per session."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Robot

Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


@pytest.fixture(scope="session")
def ur5() -> Robot:
    return Robot.load("ur5")


@pytest.fixture(scope="session")
def ur5_paper() -> Robot:
    return Robot.load("ur5-paper")


@pytest.fixture
def q0() -> np.ndarray:
    return Q0.copy()


# Hypothesis profiles: "default" keeps the quick run quick; "ci" is what CI loads
# (HYPOTHESIS_PROFILE=ci). The 10 000-example property runs are separate tests marked slow.
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile("default", max_examples=150, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("ci", max_examples=300, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "default"))
