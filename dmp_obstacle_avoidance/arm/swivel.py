"""Choosing the elbow's swivel: a search along the self-motion when a link comes near an obstacle.

The links' null-space repulsion (``arm.link_avoidance``) follows the clearance's local gradient.
Where the clearance along the self-motion is flat near the current posture, or a better swivel
lies past a worse one, that gradient stops the elbow short: on a goal beside a box the forearm
held 1 mm from it, the controller's barrier held the setpoint 11 mm short of the goal, and the
clear postures of the same pose were 1.6 rad of swivel away (docs/avoidance.md).

So when a link is within ``trigger`` of an obstacle and the setpoint is slower than
``stall_speed``, ``SwivelSearch`` traces the self-motion of the reference's current end-effector
pose (``arm.self_motion``: a step along the task's null direction, ``hold_pose`` back onto the
pose) both ways in lockstep, up to ``max_arc`` rad of joint-space arc or a joint limit, and takes
the capsules' clearance at each posture (the repulsion's analytic distances,
``compiled.segments``). A way that passes nearer an obstacle than the start (by more than
``tolerance``) ends there: the null space cannot carry a link through an obstacle. The nearest
posture clear by ``target`` is chosen, else the clearest one if it adds ``min_gain``; the IK's
posture task then pulls towards the posture ``lead`` rad along the way (near enough that the
straight line to it follows the curve), at ``posture_gain``: at the rest posture's gain (2 1/s)
a swing of 3.4 rad took 2.7 s, longer than the arm waits at a goal (seed 3's scene 45 through
``dmp-oa rollout`` stopped 20 mm short; at 6 1/s it reaches it). The search runs again every ``every`` seconds while a
link is within ``trigger``, and walks ``postures_per_second`` (4 per step at 1 kHz, about
0.5 ms), so the loop never waits for a whole one (10 ms), and takes the same time at any IK
rate. ``LinkAvoidanceConfig.swivel_search`` switches it.

- A link more than ``floor`` deep inside an obstacle starts none: that obstacle appeared on the
  arm, the repulsion's push is what brings the link out, and a swivel chosen for so deep a
  posture left the arm 9 cm short of a goal it reached without (seed 3's scene 23 through
  ``dmp-oa rollout``).
- A setpoint faster than ``stall_speed`` starts none: the search is for a swivel that holds the
  pose the arm stops at (held short by the barrier, or arriving). Choices made on the way past a
  cylinder swung the elbow to its other side, and at the goal no way back round was clear (a
  held-out trial of the default demo set stopped 19 mm short; 1 mm without the search).
- A choice lapses once the setpoint is ``expire`` from the pose it was made for (its postures
  hold that pose, not the one the arm has moved on to), and is dropped, the posture task pulling
  to the rest posture again, once no link is within the repulsion's influence.

This is a sampling of the one-dimensional self-motion manifold (Burdick 1989), the redundancy's
global side that a gradient cannot see; the same curve is the feasibility test's
(``sim.goal_feasibility.arm_clearance_along_self_motion``), which uses PyBullet's link shapes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import pinocchio as pin

from dmp_obstacle_avoidance.arm.self_motion import hold_pose
from dmp_obstacle_avoidance.compiled.segments import null_direction, segment_clearances


@dataclass
class SwivelConfig:
    trigger: float = 0.03      # m: a link this near an obstacle starts a search
    floor: float = -0.03       # m: a link deeper inside is left to the repulsion's push (see the module)
    stall_speed: float = 0.05  # m/s: a search starts only while the setpoint is slower (see the module)
    target: float = 0.05       # m of clearance that ends the search (the nearest such posture is chosen)
    min_gain: float = 0.005    # m: a posture short of ``target`` must add this much to be chosen
    tolerance: float = 0.002   # m a way may pass nearer an obstacle than the start before it ends
    step: float = 0.08         # rad of joint-space arc between searched postures
    max_arc: float = 3.2       # rad searched each way
    lead: float = 0.5          # rad along the way of the posture the posture task pulls to
    posture_gain: float = 6.0  # 1/s of the posture task while a swivel is chosen (the IK's own: 2)
    every: float = 0.1         # s between searches while a link is within ``trigger``
    expire: float = 0.05       # m the end effector may move from the pose a choice was made for
    corrections: int = 3       # Newton iterations back onto the pose per step
    postures_per_second: float = 4000.0  # a search spreads over IK steps (4 a step at 1 kHz), not one tick


class SwivelSearch:
    """The posture the IK's null space pulls to: the rest posture, or a chosen swivel's."""

    def __init__(self, repulsion, lower, upper, config: Optional[SwivelConfig] = None):
        """``lower`` / ``upper``: the joint bounds the IK keeps (its limits less its margin)."""
        self.repulsion = repulsion
        self.arm = repulsion.arm
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.config = config or SwivelConfig()
        self._data = self.arm.model.createData()       # the IK's own data stays at its reference
        self.waypoint: Optional[np.ndarray] = None     # the posture pulled to, None: the rest posture
        self.searches = 0
        self.chosen_clearance = np.nan                  # m, at the chosen posture of the last search
        self._countdown = 0
        self._pending = None                            # the search under way (a generator), if any
        n = len(repulsion.capsules)
        self._starts, self._ends = np.zeros((n, 3)), np.zeros((n, 3))
        self._searched_at = self._chosen_at = np.zeros(3)

    @property
    def active(self) -> bool:
        """A swivel is chosen: the null space pulls to its posture, not the rest posture."""
        return self.waypoint is not None

    def reset(self):
        self.waypoint, self._countdown, self.chosen_clearance, self._pending = None, 0, np.nan, None

    def posture(self, q, rest, position, velocity, dt: float) -> np.ndarray:
        """The posture target for the IK step from ``q`` towards the setpoint ``position`` moving at
        ``velocity``, ``dt`` (s) the IK's step: ``rest`` unless a swivel is chosen. Reads the
        repulsion's last clearance (``LinkRepulsion.closest``) and obstacles."""
        c, repulsion = self.config, self.repulsion
        if not (repulsion.config.enabled and repulsion.config.swivel_search) or repulsion.n_obstacles == 0 \
                or repulsion.closest >= repulsion.config.influence:
            self.reset()
            return rest
        if self.waypoint is not None and float(np.linalg.norm(position - self._chosen_at)) > c.expire:
            self.waypoint = None  # a posture of a pose the end effector has left
        per_step = max(int(round(c.postures_per_second * dt)), 1)  # the same search time at any IK rate
        if self._pending is not None:
            self._advance(per_step)
        elif c.floor <= repulsion.closest < c.trigger and self._countdown <= 0 \
                and float(np.linalg.norm(velocity)) < c.stall_speed:
            self._countdown = max(int(round(c.every / dt)), 1)
            self._pending = self.walk(q)
            self._advance(per_step)
        self._countdown -= 1
        return rest if self.waypoint is None else self.waypoint

    def _advance(self, postures: int):
        """``postures`` more postures of the search under way; its choice once it ends."""
        try:
            for _ in range(postures):
                next(self._pending)
        except StopIteration as finished:
            self._pending = None
            if finished.value is not None:
                self.waypoint, self._chosen_at = finished.value, self._searched_at

    # -------------------------------------------------------------- search
    def clearance(self, q) -> float:
        """The capsules' least clearance at ``q`` (inf: no obstacle within the influence)."""
        rep, data = self.repulsion, self._data
        pin.forwardKinematics(self.arm.model, data, q)
        for k, j in enumerate(rep.capsule_joints):
            m = data.oMi[j]
            self._starts[k] = m.rotation @ rep.local_starts[k] + m.translation
            self._ends[k] = m.rotation @ rep.local_ends[k] + m.translation
        return rep.segment_clearance(self._starts, self._ends)

    def search(self, q0) -> Optional[np.ndarray]:
        """The waypoint towards the chosen swivel of ``q0``'s pose, or None (no posture worth it)."""
        walk = self.walk(q0)
        while True:
            try:
                next(walk)
            except StopIteration as finished:
                return finished.value

    def walk(self, q0):
        """``search`` as a generator: it yields after each posture, and returns the waypoint."""
        c = self.config
        self.searches += 1
        q0 = np.array(q0, float)
        placement, J0 = self.arm.placement_and_jacobian(q0, self._data)
        position, rotation = placement.translation.copy(), placement.rotation.copy()
        self._searched_at = position
        lower, upper = self.lower, self.upper
        start = self.clearance(q0)
        e0 = null_direction(np.ascontiguousarray(J0))
        ways = [[q0.copy(), e0.copy(), True, [q0.copy()]], [q0.copy(), -e0, True, [q0.copy()]]]
        best, best_way, best_k = start, None, 0
        for k in range(1, int(c.max_arc / c.step) + 1):
            for w, way in enumerate(ways):
                q, previous, alive, path = way
                if not alive:
                    continue
                q = hold_pose(self.arm, q + c.step * previous, position, rotation, c.corrections, self._data)
                if np.any(q < lower) or np.any(q > upper):
                    way[2] = False
                    continue
                d = self.clearance(q)
                yield
                if d < start - c.tolerance:
                    way[2] = False
                    continue
                _, J = self.arm.placement_and_jacobian(q, self._data)
                direction = null_direction(np.ascontiguousarray(J))
                if direction @ previous < 0:
                    direction = -direction
                way[0], way[1] = q, direction
                path.append(q)
                if d > best:
                    best, best_way, best_k = d, w, k
            if best >= c.target or not (ways[0][2] or ways[1][2]):
                break
        self.chosen_clearance = best
        if best_way is None or (best < c.target and best < start + c.min_gain):
            return None
        path = ways[best_way][3]
        return path[min(best_k, max(int(round(c.lead / c.step)), 1))].copy()
