"""Temporal coupling: slowing a running movement down while the barrier acts.

The thesis' eq. 3.1-3.2 are invariant in ``tau``: the same movement played
over a longer ``tau`` is slower, with the spring ``alpha_z beta_z / tau^2`` and
the damping ``alpha_z / tau`` that pulls the velocity back to the DMP's own
both weaker (temporal scaling, Ijspeert et al. 2013).
The controller multiplies ``tau`` by ``slowdown`` while the collision barrier
changes the command (or by a share of it that grows with the barrier's
correction), and lets it return with a first-order lag once the barrier
lets go. Why: while the barrier slides the point round an obstacle
the DMP's velocity and the point's part ways; at the release the DMP's
damping closes that gap within ~2 tau / alpha_z (40 ms for a 1 s movement),
which is the peak acceleration of an avoidance. A slower DMP closes it more
gently and its phase waits while the point goes round. ``ydot`` is continuous
across a change of ``tau``, since ``z = tau * ydot`` is formed from the state.

The price is the movement's timing: it no longer follows the demonstrated
one wherever the barrier acts, so the controller ships it off
(``barrier_slowdown: 1``; README "Performance" has the measurements).
"""
from __future__ import annotations

import math


def slowed_time_scale(scale: float, correction: float, slowdown: float, full_correction: float,
                      return_time: float, dt: float) -> float:
    """The DMP's ``tau`` multiplier after a tick of ``dt`` seconds.

    ``correction`` is how much the barrier changed the commanded acceleration on
    the tick (m/s^2; 0 when it did not act). The multiplier rises at once to
    ``1 + (slowdown - 1) min(1, correction / full_correction)`` (any correction
    when ``full_correction`` is 0) and decays to 1 as ``1 + (scale - 1)
    exp(-dt / return_time)``. Plain scalar arithmetic, so ``compiled.tick``
    compiles this same function.
    """
    decayed = 1.0 + (scale - 1.0) * math.exp(-dt / return_time)
    if correction <= 0.0:
        return decayed
    share = 1.0 if full_correction <= 0.0 else min(1.0, correction / full_correction)
    return max(decayed, 1.0 + (slowdown - 1.0) * share)
