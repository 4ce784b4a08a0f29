"""``ObstacleSet``: the obstacles a controller keeps, and the rows its tick sees.

It owns the obstacle registry (the marker verbs go through it), places the
tool points by the measured orientation (``control.arm_points``), selects the
obstacles the tick considers (``obstacle_budget``, nearest first: near the
controlled point, a tool point or a link of the measured arm) and lays out
their rows (``control.obstacle_layout``): each grown for the coupling, its
exact growth for the barrier, and one shifted copy per tool point. Every
product is cached per version, so a tick whose obstacles and points did not
move re-uses them. The links' own rows are ``control.link_rows``'.
"""
from __future__ import annotations

from typing import Callable, Hashable, Optional, Tuple

import numpy as np

from dmp_obstacle_avoidance.common.barrier_constants import ACTIVATION
from dmp_obstacle_avoidance.control.arm_points import tool_axis_world
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.obstacle_layout import ObstacleLayout
from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry
from dmp_obstacle_avoidance.geometry.shapes import Obstacle

#: What a link may move, beyond the barrier's activation, before the next selection (m): the arm
#: moves with the setpoint, up to the gain of its maps (``arm.measured_arm``).
LINK_SELECTION_SLACK = 0.05
#: The obstacles the tick considers are re-selected when the setpoint moved this far (m).
NEAR_TOLERANCE = 0.01
#: ... and every this many joint-state updates of the measured arm (its links select obstacles too).
ARM_SELECTION_EVERY = 10
#: The tool points are re-placed (and the obstacles re-packed) when one moves farther than this (m).
TOOL_POINT_TOLERANCE = 0.002


class ObstacleSet:
    """The controller's obstacles and arm points. ``locate()`` gives ``(here, measured)``: where
    the controlled point is (the setpoint, else the measured position, else ``None``) and the
    measured position (or ``None``)."""

    def __init__(self, config: ControllerConfig, locate: Callable[[], Tuple[Optional[np.ndarray], Optional[np.ndarray]]],
                 measured_arm=None):
        self.config = config
        self._locate = locate
        self.measured_arm = measured_arm  # arm.measured_arm.MeasuredArm: its links select obstacles too
        self.registry = ObstacleRegistry(timeout=config.obstacle_timeout, estimate_velocity=True)
        self._layout = None             # ObstacleLayout of the considered obstacles (layout())
        self._layout_key = None
        self._grown = {}                # id(registry obstacle) -> (it, its inflated copy, its rounded copy)
        self._objects = []              # layout() as objects (objects()), built for _objects_layout
        self._objects_layout = None
        self.barrier_objects = []       # objects()[layout.barrier_first:], kept with it
        self._copies = {}               # id(registry obstacle) -> (it, its copies for the arm points)
        self._copies_growth = None      # (tool_points_coupling, barrier_margin) the copies were made with
        self._offsets = None            # (m, 3) world offsets of the arm points from the controlled point
        self.points_version = 0         # +1 whenever an arm point moved past its tolerance
        self._quaternion = None
        self._geometry = None
        self._config_version = None
        self._considered = ()           # the registry obstacles the tick sees (_select)
        self.over_budget = 0            # obstacles within reach beyond obstacle_budget (> 0: braking)
        self._considered_at = None      # setpoint position of the last selection
        self._considered_key = None     # (registry version, arm points version, config, its version) of it
        self._considered_version = 0

    # The verbs of ``ObstacleRegistry``: a marker conversion (or any caller) updates the obstacles
    # through these.
    def upsert(self, key: Hashable, obstacle: Obstacle, now: float, lifetime: float = 0.0,
               signature: Optional[tuple] = None) -> Optional[str]:
        """Add or replace the obstacle under ``key``; refused (the reason, and the obstacle the key
        held stays) when it is wider than ``max_obstacle_size``."""
        size = 2.0 * obstacle.bounding_radius
        if not size <= self.config.max_obstacle_size:
            return (f"{obstacle.kind} of {size:.3g} m is wider than max_obstacle_size "
                    f"({self.config.max_obstacle_size:g} m)")
        self.registry.upsert(key, obstacle, now, lifetime, signature)
        return None

    def set_config(self, config: ControllerConfig):
        """A new (validated) config: the next selection and layout use it."""
        self.config = config
        self.registry.timeout = config.obstacle_timeout

    @property
    def version(self) -> int:
        """Changes whenever the obstacle set does."""
        return self.registry.version

    def set_tool_orientation(self, quaternion):
        last = self._quaternion
        if last is not None and self._offsets is not None and \
                min(float(np.abs(quaternion - last).max()), float(np.abs(quaternion + last).max())) < 1e-3:
            return  # a rotation of at most ~0.1 degree: no point moves by the tolerance
        self._place(quaternion=quaternion)

    def _place(self, quaternion=None):
        """Place the tool points for the measured orientation (x, y, z, w)
        (``control.arm_points``); the obstacles are re-built only when a point moved
        past ``TOOL_POINT_TOLERANCE``."""
        c = self.config
        if quaternion is not None:
            self._quaternion = quaternion
        axis = tool_axis_world(self._quaternion if self._quaternion is not None else c.tool_orientation,
                               c.tool_axis)
        offsets = np.outer(np.asarray(c.tool_point_offsets, float), axis).reshape(-1, 3)
        if self._offsets is None or offsets.shape != self._offsets.shape or \
                (len(offsets) and float(np.abs(offsets - self._offsets).max()) > TOOL_POINT_TOLERANCE):
            self._offsets = offsets
            self.points_version += 1

    def select_if_stale(self, position):
        at = self._considered_at
        if self._considered_key != (self.registry.version, self.points_version, id(self.config),
                                    self.config._version, self._arm_version()) or at is None \
                or position is None or (position[0] - at[0]) ** 2 + (position[1] - at[1]) ** 2 \
                + (position[2] - at[2]) ** 2 > NEAR_TOLERANCE ** 2:
            self._select(position)

    def _select(self, position):
        """The registry obstacles the tick considers, in registry order: every one that the
        coupling or the barrier can meet before the next selection, nearest first, at most
        ``obstacle_budget``. An obstacle can be met when its bounding sphere comes within
        ``influence_radius`` of the controlled point (the coupling weighs it) or within the
        barrier's ``ACTIVATION`` of an arm point's sphere (the barrier gives it a condition), plus
        the ``NEAR_TOLERANCE`` the setpoint may move before the next selection; the others add
        nothing to the tick. More of them than the budget: ``over_budget`` counts the rest and the
        tick brakes, since leaving any out would change the command."""
        c = self.config
        self.offsets()  # placed first: placing them may bump the version compared here
        self._considered_at = None if position is None else np.array(position, float)
        self._considered_key = (self.registry.version, self.points_version, id(c), c._version, self._arm_version())
        obstacles = self.registry.obstacles()
        if position is None or not obstacles:
            within, gaps = np.arange(len(obstacles)), np.arange(len(obstacles), dtype=float)
        else:
            gaps = self._gaps(obstacles, position)
            within = np.flatnonzero(gaps <= 0.0)
        budget = c.obstacle_budget
        over = max(0, len(within) - budget)
        if over:  # the nearest, kept in registry order
            within = np.sort(within[np.argsort(gaps[within], kind="stable")[:budget]])
        considered = tuple(obstacles[i] for i in within)
        self.over_budget = over
        if len(considered) != len(self._considered) or any(a is not b for a, b in zip(considered, self._considered)):
            self._considered = considered
            self._considered_version += 1

    def _gaps(self, obstacles, position) -> np.ndarray:
        """Per obstacle, how far its bounding sphere is from being met (<= 0: it can be): the least,
        over the controlled point and the arm points, of its clearance less that point's reach."""
        c = self.config
        centers = np.array([ob.center for ob in obstacles]).reshape(-1, 3)
        bounds = np.array([ob.bounding_radius for ob in obstacles])
        offsets = self.offsets()
        points = np.vstack([position, position + offsets])
        # an arm point's copy may be a grown shape (tool_points_coupling), whose bounding sphere is at
        # most sqrt(3) times the radius larger: the selection must not leave out a row that can bind
        radii = np.concatenate([[c.obstacle_inflation], np.sqrt(3.0) * np.asarray(self._radii(), float)])
        reach = np.full(len(points), ACTIVATION + NEAR_TOLERANCE)
        reach[0] = max(c.influence_radius if c.influence_radius > 0.0 else np.inf,
                       ACTIVATION + c.barrier_margin) + NEAR_TOLERANCE
        measured = self._locate()[1]
        if c.feature_source == "measured" and measured is not None:
            reach[0] += float(np.linalg.norm(measured - position))  # features at the arm
        distance = np.linalg.norm(centers[:, None, :] - points[None, :, :], axis=2)
        gaps = (distance - bounds[:, None] - radii[None, :] - reach[None, :]).min(axis=1)
        if self.measured_arm is not None and c.arm_rows:
            links = self.measured_arm.segment_gaps(centers, bounds) - ACTIVATION - c.barrier_margin \
                - LINK_SELECTION_SLACK
            gaps = np.minimum(gaps, links)
        return gaps

    def _arm_version(self) -> int:
        """The measured arm's posture, in steps of a re-selection: every ``ARM_SELECTION_EVERY`` updates."""
        arm = self.measured_arm
        return -1 if arm is None or not self.config.arm_rows else arm.version // ARM_SELECTION_EVERY

    def _radii(self) -> tuple:
        return tuple(self.config.tool_point_radii)

    def arm_points(self) -> np.ndarray:
        """``(m, 4)``: the arm points' world positions (at the last setpoint) and radii: the
        controlled point and the tool points."""
        c = self.config
        origin = self._locate()[0]
        origin = np.zeros(3) if origin is None else origin
        offsets = self.offsets()
        points = np.vstack([origin, origin + offsets])
        radii = np.concatenate([[c.obstacle_inflation], np.asarray(self._radii(), float)])
        return np.column_stack([points, radii])

    def offsets(self) -> np.ndarray:
        c = self.config
        version = (id(c), c._version)  # per tick: compare the config's version, not its geometry
        if self._offsets is not None and version == self._config_version:
            return self._offsets
        self._config_version = version
        geometry = (tuple(c.tool_point_offsets), tuple(c.tool_axis))
        if self._offsets is None or geometry != self._geometry:
            self._geometry, self._offsets = geometry, None
            self._place()
        return self._offsets

    def layout(self) -> ObstacleLayout:
        """The considered obstacles' rows (``control.obstacle_layout``): each grown by
        ``obstacle_inflation`` for the coupling, its exact growth by ``point_clearance()`` for the
        barrier, and for every
        arm point a copy rounded by its radius (less the barrier's margin: the radius is the
        clearance the point keeps) and shifted by minus its offset: the point at ``y + o``
        touches an obstacle exactly when ``y`` touches the shifted copy, so the coupling and the
        barrier keep every point clear through the controlled point (orientation held; the
        points move rigidly with it). Unless the coupling sees the copies too
        (``tool_points_coupling``), the barrier keeps the point out of the obstacles' exact
        growth (``rounded``; a box grown into a larger box over-reaches at its corners by 0.73 r),
        while the coupling's features see the grown shape, whose surface and ray points are
        exact. Cached per version; an unchanged obstacle keeps its grown shapes."""
        c = self.config
        offsets = self.offsets()
        radii = self._radii()
        self.select_if_stale(self._locate()[0])
        clearance = self.point_clearance()
        key = (self._considered_version, c.obstacle_inflation, self.points_version, radii, c.tool_points_coupling,
               c.barrier_margin, clearance)
        if key != self._layout_key:
            inflation, exact = c.obstacle_inflation, not c.tool_points_coupling
            same_growth = self._layout_key is not None and self._layout_key[1] == inflation \
                and self._layout_key[4] == c.tool_points_coupling and self._layout_key[6] == clearance
            previous = self._grown if same_growth else {}
            self._grown = {}
            for ob in self._considered:
                grown = previous.get(id(ob))
                if grown is None or grown[0] is not ob:
                    grown = (ob, ob.inflated(inflation), ob.rounded(clearance) if exact else None)
                self._grown[id(ob)] = grown
            bodies = list(self._grown.values())
            self._layout = ObstacleLayout(
                considered=self._considered, grown=tuple(g for _, g, _ in bodies),
                exact=tuple(r for _, _, r in bodies) if exact else (), offsets=offsets,
                copy_radii=np.maximum(np.asarray(radii, float) - c.barrier_margin, 0.0),
                rigid_points=len(c.tool_point_offsets), copies_coupled=not exact)
            self._layout_key = key
        return self._layout

    def point_clearance(self) -> float:
        """The growth of the controlled point's own barrier rows: ``point_clearance`` while the
        measured arm's links have rows (they keep the flange and the wrist), else
        ``obstacle_inflation`` (the tool's radius covers the flange). Before the first joint
        states the links have no rows (the tool alone), so the tool's radius is kept then too."""
        c = self.config
        arm = self.measured_arm
        measured = c.arm_rows and arm is not None and arm.q is not None
        return c.point_clearance if measured else c.obstacle_inflation

    def objects(self):
        """Every row of ``layout()`` as an obstacle object, in row order (the numpy
        tick's input; the compiled tick packs the copies without them). A point that did not
        move keeps its copy, so re-placing the forearm points re-builds theirs only."""
        layout = self.layout()
        if self._objects_layout is layout:
            return self._objects
        c = self.config
        growth = (c.tool_points_coupling, c.barrier_margin)
        previous = self._copies if growth == self._copies_growth else {}
        self._copies_growth, self._copies = growth, {}
        radii = self._radii()
        for ob in layout.considered:
            before = previous.get(id(ob))
            before = before[1] if before is not None and before[0] is ob else ()
            copies = []
            for j, (offset, radius) in enumerate(zip(layout.offsets, radii)):
                if j < len(before) and before[j][1] == radius and np.array_equal(before[j][0], offset):
                    copies.append(before[j])
                else:
                    grow = ob.inflated if layout.copies_coupled else ob.rounded
                    copies.append((offset, radius, grow(float(layout.copy_radii[j]), center=ob.center - offset)))
            self._copies[id(ob)] = (ob, copies)
        per_obstacle = [self._copies[id(ob)][1] for ob in layout.considered]
        copies = [per_obstacle[i][j][2] for i, j in layout.copy_order()]
        self._objects = list(layout.grown) + list(layout.exact) + copies
        self.barrier_objects = self._objects[layout.barrier_first:]
        self._objects_layout = layout
        return self._objects

