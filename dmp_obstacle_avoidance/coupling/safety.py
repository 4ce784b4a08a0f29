"""The safety filter on ``C_t``: finite, bounded and, optionally, orthogonal to
``ydot`` so that ``ydot . C_t = 0`` for any weights, the condition of the
convergence proof of ch. 6 (eq. 6.1h-i)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dmp_obstacle_avoidance.common.limits import LimitFlag


@dataclass
class CouplingSafety:
    """Safety filter on ``C_t``: ``max_norm`` (0 = no clamp) and ``project_orthogonal``."""

    max_norm: float = 0.0
    project_orthogonal: bool = False

    def __post_init__(self):
        self.max_norm = float(self.max_norm)
        if not math.isfinite(self.max_norm) or self.max_norm < 0:
            raise ValueError(f"coupling max_norm must be finite and >= 0, got {self.max_norm}")
        self.project_orthogonal = bool(self.project_orthogonal)

    def apply(self, coupling: np.ndarray, yd: np.ndarray) -> tuple:
        """Filtered ``C_t`` and the ``LimitFlag`` of what acted (``"coupling_clamp" in flags`` works)."""
        flags = 0
        c = coupling
        if not np.all(np.isfinite(coupling)):
            c = np.where(np.isfinite(coupling), coupling, 0.0)
            flags |= LimitFlag.COUPLING_NONFINITE
        if self.project_orthogonal:
            speed2 = float(yd @ yd)
            if speed2 > 1e-18:
                c = c - (float(c @ yd) / speed2) * yd
        if self.max_norm > 0.0:
            norm = float(np.sqrt(c @ c))
            if norm > self.max_norm:
                c = c * (self.max_norm / norm)
                flags |= LimitFlag.COUPLING_CLAMP
        return c, LimitFlag(flags)
