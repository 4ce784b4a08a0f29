"""Temporal coupling: slowing a running movement down while the barrier acts.

The thesis' eq. 3.1-3.2 are invariant in ``tau``: the same movement played
over a longer ``tau`` is slower, with the spring ``alpha_z beta_z / tau^2`` and
the damping ``alpha_z / tau`` that pulls the velocity back to the DMP's own
both weaker (temporal scaling, Ijspeert et al. 2013).
The controller multiplies ``tau`` by ``slowdown`` while the collision barrier
changes the command, and lets it return with a first-order lag once the
barrier lets go. Why: while the barrier slides the point round an obstacle
the DMP's velocity and the point's part ways; at the release the DMP's
damping closes that gap within ~2 tau / alpha_z (40 ms for a 1 s movement),
which is the peak acceleration of an avoidance. A slower DMP closes it more
gently and its phase waits while the point goes round. ``ydot`` is continuous
across a change of ``tau``, since ``z = tau * ydot`` is formed from the state.
"""
from __future__ import annotations

import math


def slowed_time_scale(scale: float, acting: bool, slowdown: float, return_time: float, dt: float) -> float:
    """The DMP's ``tau`` multiplier after a tick of ``dt`` seconds.

    ``slowdown`` while the barrier acts on the tick (``acting``); else it decays
    to 1 as ``1 + (scale - 1) exp(-dt / return_time)``. Plain scalar
    arithmetic, so ``compiled.tick`` compiles this same function.
    """
    if acting:
        return slowdown
    return 1.0 + (scale - 1.0) * math.exp(-dt / return_time)
