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
