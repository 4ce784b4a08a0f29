"""Which limits acted on a control tick, as bit flags (no strings per tick)."""
from __future__ import annotations

import enum


class LimitFlag(enum.IntFlag):
    """Bits of ``Setpoint.limit_flags``; the compiled tick uses the same values."""

    NONE = 0
    ACCELERATION = 1          # |a| clipped to max_acceleration
    VELOCITY = 2              # |v| clipped to max_velocity
    WORKSPACE = 4             # position clipped into the workspace box
    NONFINITE = 8             # a non-finite setpoint: held at the measured position
    COUPLING_CLAMP = 16       # |C_t| clamped to coupling_max
    COUPLING_NONFINITE = 32   # a non-finite C_t component replaced by 0
    GOAL_REACHED = 64         # not a limit: the movement settled at its goal
    BARRIER = 128             # the collision barrier changed the acceleration
    BARRIER_BRAKE = 256       # ... and could not meet its condition within max_acceleration: braking
    JERK = 512                # the acceleration's change clipped to max_jerk * dt

    def __contains__(self, other):
        """``"velocity" in flags`` as well as ``LimitFlag.VELOCITY in flags``."""
        if isinstance(other, str):
            return other in LimitFlag.names(self)
        return super().__contains__(other)

    @classmethod
    def names(cls, flags: int) -> tuple:
        """The lower-case names of the limits in ``flags`` (GOAL_REACHED excluded)."""
        return tuple(f.name.lower() for f in _LIMITS if flags & f)


_LIMITS = [f for f in LimitFlag if f not in (LimitFlag.NONE, LimitFlag.GOAL_REACHED)]
