"""``CompiledTick``: the controller's moving tick through the numba kernel.

It owns the packed arrays and keeps them current: the DMP and the coupling
models are packed once, the obstacles when the controller's obstacle list
changes, the limits when the config (or the coupling's safety) changes. The
DMP state and the setpoint live in the packed arrays; the controller's
``DMPState`` fields and ``position`` / ``velocity`` / ``acceleration`` are
views of them, re-adopted whenever Python code rebinds one.
"""
from __future__ import annotations

import numpy as np

from dmp_obstacle_avoidance.common.barrier_constants import ACTIVATION, LR_MAP, LR_POINT, LR_RADIUS, LR_WIDTH
from dmp_obstacle_avoidance.compiled.packing import PackedCoupling, PackedDMP, PackedObstacles, pack_coupling
from dmp_obstacle_avoidance.compiled.tick import (CF_BARRIER, CF_BARRIER_ACTIVATION, CF_BARRIER_CURVATURE,
                   CF_BARRIER_GOAL_MARGIN, CF_BARRIER_GOAL_RADIUS, CF_BARRIER_K0, CF_BARRIER_K1, CF_BARRIER_MARGIN,
                   CF_BARRIER_SLIDE, CF_BARRIER_OVER_THE_TOP, CF_BARRIER_SLOWDOWN, CF_BARRIER_EMERGENCY_GAIN,
                   CF_BARRIER_EMERGENCY_ACCELERATION,
                   CF_BARRIER_SLOWDOWN_CORRECTION, CF_BARRIER_SLOWDOWN_RETURN, CF_MAX_JERK, CF_COUPLING_MAX,
                   CF_DT, CF_GOAL_TOLERANCE, CF_INFLUENCE_BAND,
                   CF_INFLUENCE_RADIUS, CF_MAX_ACCELERATION, CF_MAX_VELOCITY, CF_MEASURED_FEATURES,
                   CF_BARRIER_FIRST, CF_COUPLING_OBSTACLES, CF_JOINT_LIMIT_MARGIN, CF_PHASE_GAIN, CF_PROJECT,
                   CF_SETTLE_SPEED, CF_WIDTH,
                   CF_WORKSPACE_MAX, CF_WORKSPACE_MIN,
                   ST_GOAL, ST_GOAL_TARGET, ST_T, ST_TAU, ST_TIME_SCALE, ST_WIDTH, ST_X, ST_Y, ST_Y0, ST_YD, ST_YDD,
                   moving_tick)

_STATE_FIELDS = (("y", ST_Y), ("yd", ST_YD), ("ydd", ST_YDD), ("goal", ST_GOAL),
                 ("goal_target", ST_GOAL_TARGET), ("y0", ST_Y0))
_SETPOINT_FIELDS = (("position", 0), ("velocity", 3), ("acceleration", 6))


class CompiledTick:
    def __init__(self, dmp: PackedDMP, coupling: PackedCoupling, coupling_object, dmp_object):
        self.dmp = dmp
        self.coupling = coupling
        self._coupling_object = coupling_object
        self._dmp_object = dmp_object
        self.state = np.zeros(ST_WIDTH)
        self.setpoint = np.zeros(9)
        self.measured = np.zeros(6)
        self.cfg = np.zeros(CF_WIDTH)
        self.out = np.zeros(3)
        self.scratch = np.zeros(16)
        self._state_views = [(name, self.state[i:i + 3]) for name, i in _STATE_FIELDS]
        self._setpoint_views = [(name, self.setpoint[i:i + 3]) for name, i in _SETPOINT_FIELDS]
        self._cfg_key = None
        self._layout = None
        self.obstacles = PackedObstacles([], coupling)
        self._no_links = np.zeros((0, LR_WIDTH))
        self._link_normals, self._link_bounds = np.zeros((1, 3)), np.zeros(1)
        self._link_capsules, self._link_obstacles = np.zeros(1, np.int64), np.zeros(1, np.int64)
        self._link_points = np.zeros((1, 3))
        self._link_stiff = np.zeros(1, np.int64)
        self.braked = np.full(1, -1, np.int64)

    @classmethod
    def build(cls, controller):
        """A runner for the controller's DMP and coupling, or ``None`` if the
        coupling is not a packable linear model (the numpy tick is used then)."""
        packed = pack_coupling(controller.coupling)
        if packed is None or controller.dmp.n_dims != 3:
            return None
        return cls(PackedDMP(controller.dmp), packed, controller.coupling, controller.dmp)

    # ------------------------------------------------------------ packing
    def _refresh(self, controller):
        if controller.coupling is not self._coupling_object or controller.dmp is not self._dmp_object:
            packed = pack_coupling(controller.coupling)
            if packed is None:
                raise ValueError("the controller's coupling changed to one the compiled tick cannot pack")
            self.coupling, self._coupling_object = packed, controller.coupling
            self.dmp, self._dmp_object = PackedDMP(controller.dmp), controller.dmp
            self._cfg_key = None
            self._layout = None
        config, safety = controller.config, controller.coupling.safety
        key = (id(config), config._version, safety.max_norm, safety.project_orthogonal)
        if key != self._cfg_key:
            self._cfg_key = key
            cfg = self.cfg
            cfg[CF_MAX_VELOCITY] = config.max_velocity
            cfg[CF_MAX_ACCELERATION] = config.max_acceleration
            cfg[CF_COUPLING_MAX] = safety.max_norm
            cfg[CF_PROJECT] = float(safety.project_orthogonal)
            cfg[CF_MEASURED_FEATURES] = float(config.feature_source == "measured")
            cfg[CF_PHASE_GAIN] = config.phase_stop_gain
            cfg[CF_INFLUENCE_RADIUS] = config.influence_radius
            cfg[CF_INFLUENCE_BAND] = config.influence_band
            cfg[CF_GOAL_TOLERANCE] = config.goal_tolerance
            cfg[CF_SETTLE_SPEED] = config.settle_speed
            cfg[CF_WORKSPACE_MIN:CF_WORKSPACE_MIN + 3] = config.workspace_min
            cfg[CF_WORKSPACE_MAX:CF_WORKSPACE_MAX + 3] = config.workspace_max
            cfg[CF_MAX_JERK] = config.max_jerk
            cfg[CF_BARRIER] = float(config.barrier)
            cfg[CF_BARRIER_MARGIN] = config.barrier_margin
            cfg[CF_BARRIER_GOAL_MARGIN] = config.barrier_goal_margin
            cfg[CF_BARRIER_GOAL_RADIUS] = config.barrier_goal_radius
            cfg[CF_JOINT_LIMIT_MARGIN] = config.joint_limit_margin
            cfg[CF_BARRIER_K0] = config.barrier_k0
            cfg[CF_BARRIER_K1] = config.barrier_k1
            cfg[CF_BARRIER_ACTIVATION] = ACTIVATION
            cfg[CF_BARRIER_SLIDE] = config.barrier_slide
            cfg[CF_BARRIER_OVER_THE_TOP] = config.barrier_over_the_top
            cfg[CF_BARRIER_EMERGENCY_GAIN] = config.barrier_emergency_gain
            cfg[CF_BARRIER_EMERGENCY_ACCELERATION] = config.barrier_emergency_acceleration
            cfg[CF_BARRIER_SLOWDOWN] = config.barrier_slowdown
            cfg[CF_BARRIER_SLOWDOWN_RETURN] = config.barrier_slowdown_return
            cfg[CF_BARRIER_SLOWDOWN_CORRECTION] = config.barrier_slowdown_correction
            self._needs_measured = config.feature_source == "measured" or config.phase_stop_gain > 0
        layout = controller.obstacle_layout()
        if layout is not self._layout:
            self._layout = layout
            if layout.copies_coupled:  # grown copies: their rows come from the objects
                self.obstacles = PackedObstacles(controller.obstacles(), self.coupling, layout.coupling_rows)
            else:
                self.obstacles = PackedObstacles.from_layout(layout, self.coupling)
        self.cfg[CF_COUPLING_OBSTACLES] = layout.coupling_rows
        self.cfg[CF_BARRIER_FIRST] = layout.barrier_first
        self.cfg[CF_BARRIER_CURVATURE] = layout.curvature_rows if config.barrier_curvature else 0

    def _adopt(self, owner, views):
        for name, view in views:
            current = getattr(owner, name)
            if current is not view:
                view[:] = current
                setattr(owner, name, view)

    # --------------------------------------------------------------- tick
    def step(self, controller, dt: float) -> int:
        self._refresh(controller)
        state = controller.state
        self._adopt(state, self._state_views)
        self._adopt(controller, self._setpoint_views)
        st = self.state
        st[ST_X], st[ST_T], st[ST_TAU], st[ST_TIME_SCALE] = state.x, state.t, state.tau, state.time_scale
        if self._needs_measured:
            self.measured[0:3] = controller.measured_position
            self.measured[3:6] = controller.measured_velocity
        self.cfg[CF_DT] = dt
        d, c, o = self.dmp, self.coupling, self.obstacles
        link_rows = controller.current_barrier_rows()
        n_links = len(link_rows)
        if n_links > len(self._link_bounds):
            self._link_normals, self._link_bounds = np.zeros((n_links, 3)), np.zeros(n_links)
            self._link_capsules, self._link_obstacles = np.zeros(n_links, np.int64), np.zeros(n_links, np.int64)
            self._link_points = np.zeros((n_links, 3))
            self._link_stiff = np.zeros(n_links, np.int64)
        packed = controller.link_rows
        flags = moving_tick(d.weights, d.centers, d.widths, d.params, st, self.setpoint, self.measured, self.cfg,
                            c.model_options, c.model_scalars, c.distance_decays, c.angle_decays, c.phi3_decays,
                            c.model_weights, c.network, c.activations, o.obstacle_codes, o.obstacle_rows,
                            o.surface_points, o.n,
                            self.out, c.phi, self.scratch, d.psi,
                            link_rows if n_links else self._no_links, n_links, packed.kinds, packed.obstacle_rows,
                            self._link_normals, self._link_bounds, self._link_capsules, self._link_points,
                            self._link_obstacles, self._link_stiff, self.braked)
        controller.record_brake(int(self.braked[0]))
        state.x, state.t, state.time_scale = float(st[ST_X]), float(st[ST_T]), float(st[ST_TIME_SCALE])
        controller.last_coupling = self.out.copy()
        return flags

    def warm_up(self):
        """Compile the kernel (or load it from numba's on-disk cache) on a
        throw-away state, with one obstacle of each shape."""
        from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere
        obstacles = [Sphere([0.5, 0.0, 0.5], 0.05), Ellipsoid([0.5, 0.1, 0.5], [0.03, 0.04, 0.05]),
                     Cylinder([0.4, 0.0, 0.5], 0.03, 0.2), Box([0.6, 0.0, 0.5], [0.05, 0.06, 0.07])]
        packed = PackedObstacles(obstacles, self.coupling)
        state, setpoint, measured, cfg = np.zeros(ST_WIDTH), np.zeros(9), np.zeros(6), self.cfg.copy()
        state[ST_Y:ST_Y + 3] = (0.3, 0.0, 0.5)
        state[ST_YD:ST_YD + 3] = (0.2, 0.0, 0.0)
        state[ST_GOAL:ST_GOAL + 3] = state[ST_GOAL_TARGET:ST_GOAL_TARGET + 3] = (0.7, 0.0, 0.5)
        state[ST_X], state[ST_TAU], state[ST_TIME_SCALE] = 1.0, 1.0, 1.0
        cfg[CF_BARRIER_SLOWDOWN], cfg[CF_BARRIER_SLOWDOWN_RETURN] = 2.0, 0.1
        cfg[CF_DT], cfg[CF_MAX_VELOCITY], cfg[CF_MAX_ACCELERATION] = 0.001, 1.0, 10.0
        cfg[CF_COUPLING_OBSTACLES], cfg[CF_BARRIER_FIRST] = len(obstacles), 0
        cfg[CF_WORKSPACE_MIN:CF_WORKSPACE_MIN + 3], cfg[CF_WORKSPACE_MAX:CF_WORKSPACE_MAX + 3] = -2.0, 2.0
        d, c = self.dmp, self.coupling
        moving_tick(d.weights, d.centers, d.widths, d.params, state, setpoint, measured, cfg,
                    c.model_options, c.model_scalars, c.distance_decays, c.angle_decays, c.phi3_decays, c.model_weights,
                    c.network, c.activations, packed.obstacle_codes, packed.obstacle_rows, packed.surface_points, packed.n,
                    np.zeros(3), c.phi, np.zeros(16), d.psi, *self._warm_up_links(packed))

    def _warm_up_links(self, packed):
        """One link row on the first obstacle (a capsule point 10 cm from it, moving with the tool)."""
        rows = np.zeros((1, LR_WIDTH))
        rows[0, LR_POINT:LR_POINT + 3] = packed.obstacle_rows[0, :3] + (0.0, 0.0, 0.15)
        rows[0, LR_MAP:LR_MAP + 9] = np.eye(3).reshape(-1)
        rows[0, LR_RADIUS] = 0.05
        return (rows, 1, packed.obstacle_codes[:, 0].copy(), packed.obstacle_rows, np.zeros((1, 3)), np.zeros(1),
                np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros(1, np.int64), np.zeros(1, np.int64),
                np.zeros(1, np.int64))
