"""Seeded timing patterns of a busy machine, for ``ClosedLoop.run``.

Measured through ``dmp-oa demo`` with two busy loops on the one core the three
nodes shared (``taskset -c 0``, docs/architecture.md, "Late ticks"):

- ``iiwa_sim`` behind real time steps the physics in batches: its ``ee_state``
  gaps read 8-9 ms median, 23-30 ms p99, up to 42 ms. ``physics_batches``: 4-9
  steps, and 15-44 in one batch of seven.
- the controller's 1 kHz timer: 140-280 Hz, p99 period 16-26 ms.
  ``late_ticks``: 3-5 ms apart, and 10-25 ms in one tick of eight.
"""
from __future__ import annotations

import numpy as np

#: what ``timing`` replays, in a line (the command line's help and output)
SUMMARY = ("iiwa_sim's physics in batches of 4-44 ms (the setpoints reach the physics, and the states the "
           "controller, only between them), the controller's ticks 3-25 ms apart")


def physics_batches(seed: int, n: int = 3000) -> np.ndarray:
    """``n`` batch lengths (physics steps of 1 ms) for ``ClosedLoop.run(physics_batches=...)``."""
    rng = np.random.default_rng(seed)
    return np.where(rng.random(n) < 0.15, rng.integers(15, 45, n), rng.integers(4, 10, n))


def late_ticks(seed: int, n: int = 3000) -> np.ndarray:
    """``n`` intervals (physics steps of 1 ms) between controller ticks for ``ClosedLoop.run(tick_gaps=...)``."""
    rng = np.random.default_rng(seed)
    return np.where(rng.random(n) < 0.125, rng.integers(10, 26, n), rng.integers(3, 6, n))


def timing(seed: int) -> dict:
    """``ClosedLoop.run``'s keyword arguments for both patterns with ``seed`` (``dmp-oa simulate --busy-machine``)."""
    return {"physics_batches": physics_batches(seed), "tick_gaps": late_ticks(seed)}
