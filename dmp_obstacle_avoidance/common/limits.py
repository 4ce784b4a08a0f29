"""Which limits acted on a control tick, as bit flags (no strings per tick)."""
from __future__ import annotations

import enum
import functools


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
    BARRIER_EMERGENCY = 1024  # a barrier condition's stiff bound in force (common.barrier_bound): up to
                              # barrier_emergency_acceleration

    def __contains__(self, other):
        """``"velocity" in flags`` as well as ``LimitFlag.VELOCITY in flags``."""
        if isinstance(other, str):
            return other in LimitFlag.names(self)
        return super().__contains__(other)

    @classmethod
    def names(cls, flags: int) -> tuple:
        """The lower-case names of the limits in ``flags`` (GOAL_REACHED excluded)."""
        return _names(int(flags))


_LIMITS = [(int(f), f.name.lower()) for f in LimitFlag if f not in (LimitFlag.NONE, LimitFlag.GOAL_REACHED)]


@functools.lru_cache(maxsize=1024)
def _names(flags: int) -> tuple:
    # every tick asks: an enum's bit operations cost microseconds each, a cached tuple nothing
    return tuple(name for bit, name in _LIMITS if flags & bit)


#: 1/s: near ``max_velocity`` the acceleration along the velocity is held to
#: ``SPEED_LIMIT_GAIN * (max_velocity - |v|)``, so the speed approaches its limit
#: exponentially (time constant 50 ms) and the hard clip behind it has next to nothing
#: to do: a clip alone steps the acceleration (measured: 1.7-2.1 m/s^2 in one tick when
#: the barrier's sliding pushed a movement past the limit). The bound moves by at most
#: ``SPEED_LIMIT_GAIN * max_acceleration * dt`` per tick (0.2 m/s^2 at the defaults).
SPEED_LIMIT_GAIN = 20.0
