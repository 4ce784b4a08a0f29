"""Shared fixtures (demo trajectories), and the suite's three tiers.

Every test is in one tier, a marker (``pytest -m core``, ``-m ros``, ``-m system``):

* ``ros``: starts nodes as processes and talks to them over DDS (a module in ``ROS``);
* ``system``: runs whole movements through obstacles -- through the controller, the
  closed loop with physics, the command line or the three nodes (a module in ``SYSTEM``,
  or a test marked ``@pytest.mark.system``);
* ``core``: the rest, one component on a few inputs (minutes: ``pytest -m core``).

Across the tiers, ``exclusive`` marks the modules whose tests start ROS nodes (``ROS`` and the
system tests of the running nodes) or a pool of worker processes of their own (``EXCLUSIVE``):
``make test`` runs them in one process, with the cores to themselves, after the others, which
compute in simulated time, have run a pytest-xdist worker per core.
"""
import numpy as np
import pytest

TIERS = ("core", "ros", "system")
ROS = {"test_dmp_controller_node", "test_iiwa_sim_node", "test_arm_bridge_node", "test_obstacle_scenario_node", "test_package_layout"}
SYSTEM = {"test_whole_system", "test_cli_demo", "test_cli", "test_cli_learning", "test_closed_loop", "test_rollout",
          "test_default_model", "test_bench_bounds"}
EXCLUSIVE = ROS | {"test_whole_system", "test_cli_demo", "test_rollout"}


def pytest_collection_modifyitems(items):
    for item in items:
        module = item.module.__name__.rpartition(".")[2]
        if module in EXCLUSIVE:
            item.add_marker("exclusive")
        if any(item.get_closest_marker(tier) for tier in TIERS):
            continue
        item.add_marker("ros" if module in ROS else "system" if module in SYSTEM else "core")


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
