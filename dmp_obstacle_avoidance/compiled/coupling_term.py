"""A coupling model as the callable ``C_t(t, y, yd, obstacles, goal, tau)`` that the
unrolls take, evaluated by the compiled kernel (``compiled.coupling.coupling_raw``)
instead of numpy: the same numbers (held equal by a test), for the loops that
call the term once a step (the corrective iterations of learning)."""
from __future__ import annotations

import numpy as np

from dmp_obstacle_avoidance.compiled.packing import PackedObstacles, pack_coupling
from dmp_obstacle_avoidance.compiled.coupling import coupling_raw


class CompiledCouplingTerm:
    def __init__(self, model):
        self.model = model
        self.safety = model.safety
        self.packed = pack_coupling(model)
        if self.packed is None:
            raise ValueError(f"{type(model).__name__} has no compiled form")
        self._obstacles = (None, None)
        self._scratch, self._out = np.zeros(16), np.zeros(3)

    def _packed_obstacles(self, obstacles) -> PackedObstacles:
        """The rows of ``obstacles``, packed once while the same objects come back (they are
        kept, so their ids cannot be reused by new ones)."""
        held, packed = self._obstacles
        if held is None or len(held) != len(obstacles) or any(a is not b for a, b in zip(held, obstacles)):
            held = tuple(obstacles)
            self._obstacles = (held, PackedObstacles(list(held), self.packed))
        return self._obstacles[1]

    def raw(self, y, yd, obstacles, goal=None, tau: float = 1.0) -> np.ndarray:
        p, o = self.packed, self._packed_obstacles(obstacles)
        has_goal = goal is not None
        coupling_raw(p.model_options, p.model_scalars, p.distance_decays, p.angle_decays, p.phi3_decays,
                     p.model_weights, p.network, p.activations, o.obstacle_codes, o.obstacle_rows, o.surface_points,
                     o.n, np.asarray(y, float), np.asarray(yd, float),
                     np.asarray(goal, float) if has_goal else np.zeros(3), has_goal, float(tau), 0.0, 0.0,
                     p.phi, self._scratch, self._out)
        return self._out.copy()

    def __call__(self, t, y, yd, obstacles, goal=None, tau: float = 1.0) -> np.ndarray:
        return self.safety.apply(self.raw(y, yd, obstacles, goal, tau), np.asarray(yd, float))[0]
