"""Shared fixtures: demo trajectories used across the core tests."""
import numpy as np
import pytest


def minimum_jerk(t, y0, goal, duration):
    """Flash & Hogan minimum-jerk profile from y0 to goal over duration."""
    s = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)
    shape = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return np.asarray(y0) + np.outer(shape, np.asarray(goal) - np.asarray(y0))


@pytest.fixture
def bump_demo():
    """3-D minimum-jerk reach with a lateral bump: 1000 samples over 1 s."""
    t = np.linspace(0.0, 1.0, 1000)
    y0 = np.array([0.4, -0.3, 0.5])
    goal = np.array([0.4, 0.3, 0.6])
    y = minimum_jerk(t, y0, goal, 1.0)
    y[:, 0] += 0.08 * np.sin(np.pi * t) ** 2
    return t, y
