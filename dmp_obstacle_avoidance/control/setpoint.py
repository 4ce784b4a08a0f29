"""``Setpoint``: what one control tick commands."""
from __future__ import annotations

from dmp_obstacle_avoidance.common.limits import LimitFlag


class Setpoint:
    """One tick's command. ``limit_flags`` are ``LimitFlag`` bits; ``limits``
    and ``status`` name them only when asked (not on every tick)."""

    __slots__ = ("position", "velocity", "acceleration", "phase", "mode", "coupling", "limit_flags")

    def __init__(self, position, velocity, acceleration, phase, mode, coupling, limit_flags=0):
        self.position, self.velocity, self.acceleration = position, velocity, acceleration
        self.phase, self.mode, self.coupling, self.limit_flags = phase, mode, coupling, limit_flags

    @property
    def limits(self) -> tuple:
        return LimitFlag.names(self.limit_flags)

    @property
    def status(self) -> str:
        names = self.limits
        return self.mode if not names else f"{self.mode} (limited: {', '.join(names)})"
