"""The controller's parameters, declared once: the ``dmp_controller`` node's
table (name, type, default, range, unit, description, live or restart-only).

Everything else comes from it (``common.parameters``): ``ControllerConfig``
(the entries of group ``controller``), ``control.coupling_factory.CouplingParameters``
(group ``coupling``), the node's ROS parameter descriptors, the shipped
``config/controller.yaml`` and ``docs/parameters.md`` (group ``node``: the
node's own, e.g. its rate). Adding a parameter is one entry here plus its use.
"""
from __future__ import annotations

import math

import numpy as np

from dmp_obstacle_avoidance.common.parameters import CPU_NICE, FRAME_ID, Parameter, check_fields, config_dataclass, \
    parameter_table
from dmp_obstacle_avoidance.perception.config import POINTS_PARAMETERS

P = Parameter

#: ``dmp_controller``'s parameters.
CONTROLLER = parameter_table(
    P("rate_hz", 1000.0, "control rate", "Hz", (10.0, 2000.0)),
    P("executor", "events", "rclpy executor: single | events (events keeps 1 kHz beside other nodes)",
      choices=("single", "events")),
    CPU_NICE,
    P("backend", "compiled", "moving tick: compiled (numba kernel) | numpy (the reference)",
      choices=("compiled", "numpy"), group="controller"),
    P("model_file", "", "learnt coupling model (.npz); empty = the default model (use_learnt_model)", group="coupling"),
    P("use_learnt_model", True, "model_file empty: the default learnt model; false: hand-tuned only", group="coupling"),
    P("model_family", "auto", "the learnt model's family: auto (what the file holds) | linear | neural; a file of "
      "the other family is refused", choices=("auto", "linear", "neural"), group="coupling"),
    P("untrained_shapes", "hand_tuned", "obstacles of shapes the model was not trained on: hand_tuned | model",
      choices=("hand_tuned", "model"), group="coupling"),
    P("movement_duration", 2.0, "tau of a new movement", "s", (0.1, 3600.0), live=True, group="controller"),
    P("default_goal", [0.5, 0.3, 0.5], "goal of ~/start (world)", "m", (-2.0, 2.0), length=3, live=True, group="controller"),
    P("gamma", [4000.0, 4000.0, 40.0], "hand-tuned gamma_1..3 (eq. 5.1b)", "", (0.0, 1e6), length=3, group="coupling"),
    P("k", 2.0, "hand-tuned distance decay k", "1/m", (0.0, 100.0), group="coupling"),
    P("beta", 20.0 / math.pi, "hand-tuned angular decay beta", "1/rad", (0.0, 100.0), group="coupling"),
    P("coupling_max", 4.0, "clamp on |C_t| (it acts as C_t / tau^2 on the acceleration); 0 = none. 4: the coupling "
      "steers early and gently and the barrier keeps the clearance (docs/avoidance.md: shorter paths through the physics "
      "and offline, the same successes); the thesis' unclamped term, with the barrier, detours further",
      "m/s^2", (0.0, 1e6), live=True, group="coupling"),
    P("project_orthogonal", True, "project C_t orthogonal to ydot (ch. 6 convergence)", live=True, group="coupling"),
    P("feature_source", "dmp", "state the features see: dmp | measured", choices=("dmp", "measured"), live=True, group="controller"),
    P("phase_stop_gain", 0.0, "phase stopping alpha (eq. 3.2); 0 = off", "1/m^2", (0.0, 1e6), live=True, group="controller"),
    P("max_velocity", 1.0, "setpoint speed limit", "m/s", (0.01, 10.0), live=True, group="controller"),
    P("max_acceleration", 7.5, "setpoint acceleration limit (7.5: the measured end effector's p90 peak "
      "stays under 8 m/s^2 through the physics; on the tuning scenes 10 changed no outcome)", "m/s^2",
      (0.1, 200.0), live=True, group="controller"),
    P("max_jerk", 1000.0, "limit on the setpoint acceleration's change (an obstacle appearing, the "
      "coupling switching on); 0 = none", "m/s^3", (0.0, 1e6), live=True, group="controller"),
    P("barrier", True, "collision barrier on the acceleration: the setpoint stays outside every inflated "
      "obstacle whatever the coupling does (control/barrier.py)", live=True, group="controller"),
    P("barrier_margin", 0.005, "distance the barrier keeps beyond the inflated surface", "m", (0.0, 0.5),
      live=True, group="controller"),
    P("barrier_goal_margin", 0.002, "the links' margin near the goal, where the arm is nearly at rest "
      "(common/barrier_margin.py); barrier_margin or more = the same margin everywhere", "m", (0.0, 0.5),
      live=True, group="controller"),
    P("barrier_goal_radius", 0.03, "within this distance of the goal the links' margin falls linearly from "
      "barrier_margin to barrier_goal_margin, reached at half of it; 0 = off", "m", (0.0, 0.5),
      live=True, group="controller"),
    P("barrier_k0", 225.0, "barrier gain k0 of h'' + k1 h' + k0 h >= 0 (lambda^2)", "1/s^2", (0.0, 1e5),
      live=True, group="controller"),
    P("barrier_k1", 30.0, "barrier gain k1 (2 lambda)", "1/s", (0.0, 1e3), live=True, group="controller"),
    P("barrier_emergency_gain", 50.0, "the barrier's stiff bound near contact: each condition also keeps the "
      "distance to contact with a double pole at -this, and the larger bound holds (common/barrier_bound.py: "
      "an obstacle appearing close to a fast link); 0 = off", "1/s", (0.0, 1e3), live=True, group="controller"),
    P("barrier_emergency_acceleration", 40.0, "the acceleration the barrier may use while a stiff bound is in "
      "force (above max_acceleration; at or below it: max_acceleration)", "m/s^2", (0.0, 500.0), live=True,
      group="controller"),
    P("barrier_slide", 1.0, "share of the push the barrier blocks that becomes sliding along the obstacle "
      "(towards the goal; no deadlock behind an obstacle); 0 = the plain projection", "", (0.0, 10.0), live=True, group="controller"),
    P("barrier_over_the_top", 0.0, "the way round an obstacle the slide takes: 0 = towards the obstacle's "
      "nearest rim; 1 = over the top where the way to the goal is not vertical (shorter detours for the "
      "barrier alone, measured in docs/avoidance.md, but one more goal missed through the physics); "
      "between, the blend", "", (0.0, 1.0), live=True, group="controller"),
    P("barrier_curvature", True, "the barrier's condition keeps the curvature term u^T (Hess d) u of h'' (exact "
      "for convex obstacles: the point may curve round an obstacle as its surface curves away) for the "
      "controlled point and the tool points, which move with it; false = n . a alone, sufficient, but it "
      "flings the point off along each tangent", live=True, group="controller"),
    P("barrier_slowdown", 1.0, "the DMP's tau is multiplied by this while the barrier changes the command "
      "(temporal coupling: a slower DMP pulls the point back onto its path more gently once the barrier "
      "lets go, and its phase waits while the point goes round; but the movement's timing departs from the "
      "demonstrations'); 1 = off", "", (1.0, 10.0), live=True, group="controller"),
    P("barrier_slowdown_correction", 0.0, "the barrier's change of the commanded acceleration at which the "
      "slow-down is full (a smaller change slows in proportion, so a barrier that barely acts keeps the "
      "movement's timing); 0 = full at any change", "m/s^2", (0.0, 100.0), live=True, group="controller"),
    P("barrier_slowdown_return", 0.1, "time constant of tau's return to nominal once the barrier lets go",
      "s", (0.001, 10.0), live=True, group="controller"),
    P("workspace_min", [-0.9, -0.9, 0.05], "workspace box lower corner", "m", (-5.0, 5.0), length=3, live=True, group="controller"),
    P("workspace_max", [0.9, 0.9, 1.2], "workspace box upper corner", "m", (-5.0, 5.0), length=3, live=True, group="controller"),
    P("ee_timeout", 0.05, "pause the movement when ee_state is older (the setpoint brakes to rest at "
      "max_acceleration; the same movement resumes with fresh states)", "s", (0.001, 10.0), live=True, group="controller"),
    P("obstacle_timeout", 0.0, "drop obstacles not refreshed within this; 0 = keep", "s", (0.0, 3600.0),
      live=True, group="controller"),
    P("obstacle_prediction_period", 0.02, "a moving obstacle (its velocity given or estimated) not heard of "
      "for this long is carried at its velocity to now, and again every period: a sensor's frame period "
      "does not come off the clearance; 0 = off (where it was last seen)", "s", (0.0, 1.0), live=True,
      group="controller"),
    P("obstacle_prediction_horizon", 0.3, "the farthest a moving obstacle is carried past its last message",
      "s", (0.0, 5.0), live=True, group="controller"),
    P("retarget_radius", 0.1, "a new goal this close retargets the running movement; farther: a new movement",
      "m", (0.0, 10.0), live=True, group="controller"),
    P("obstacle_inflation", 0.04, "grow obstacles by the tool's radius: the coupling avoids a point "
      "(the iiwa flange reaches ~4 cm beyond the controlled point)", "m", (0.0, 0.5), live=True, group="controller"),
    P("point_clearance", 0.01, "the clearance the barrier keeps round the controlled point itself: what the "
      "tool adds beyond the arm's last link (the links' rows keep the arm itself clear; the coupling's "
      "features still see obstacles grown by obstacle_inflation); with arm_rows off, or before the first "
      "joint_states, the barrier keeps obstacle_inflation", "m", (0.0, 0.5), live=True, group="controller"),
    P("arm_rows", True, "a barrier row for every link of the measured arm (joint_states, the URDF's collision "
      "geometry as capsules) besides the controlled point; false = the tool alone", live=True, group="controller"),
    P("joint_limit_rows", True, "with arm_rows, a barrier row for every joint of the measured arm near one of "
      "its URDF limits, on the joint's motion that the commanded end-effector motion needs: the setpoint "
      "goes nowhere the arm cannot follow (compiled/links.py)", live=True, group="controller"),
    P("joint_limit_margin", 0.01, "how far inside each URDF joint limit the joint-limit rows keep the joint "
      "(as the IK's limit_margin, which the arm_bridge and iiwa_sim keep)", "rad", (0.0, 0.5), live=True,
      group="controller"),
    P("urdf_path", "", "the arm's URDF file when robot_description is empty; both empty = pybullet_data's "
      "kuka_iiwa/model.urdf", group="controller"),
    P("robot_description", "", "the arm's URDF text (the ROS convention); wins over urdf_path", group="controller"),
    P("end_effector_frame", "lbr_iiwa_link_7", "the URDF frame that carries the controlled point",
      group="controller"),
    P("tool_offset", [0.0, 0.0, 0.05], "the controlled point in end_effector_frame (the iiwa's flange face)",
      "m", (-2.0, 2.0), length=3, group="controller"),
    P("joint_state_timeout", 0.1, "joint_states older than this while moving pause the movement (the links' "
      "rows would be stale); before the first joint_states the controller runs with the tool alone, unless "
      "require_joint_states", "s", (0.001, 10.0), live=True, group="controller"),
    P("require_joint_states", False, "hold until the first joint_states arrives (no tool-alone running)",
      live=True, group="controller"),
    P("tool_point_offsets", [], "a tool the URDF does not carry, as spheres along the tool axis: their "
      "centres' distances from the controlled point towards the wrist (the coupling and the barrier keep "
      "each clear through the controlled point)", "m", (-1.0, 1.0), live=True, group="controller"),
    P("tool_point_radii", [], "radius of each tool point (as many as tool_point_offsets)",
      "m", (0.0, 0.5), live=True, group="controller"),
    P("tool_axis", [0.0, 0.0, -1.0], "tool axis in the end-effector frame, from the controlled point towards "
      "the wrist", "", (-1.0, 1.0), length=3, live=True, group="controller"),
    P("tool_orientation", [0.0, 1.0, 0.0, 0.0], "end-effector orientation (x, y, z, w) assumed until ee_state "
      "brings one", "", (-1.0, 1.0), length=4, live=True, group="controller"),
    P("tool_points_coupling", False, "the coupling term acts on the tool points too (the barrier always does)",
      live=True, group="controller"),
    P("influence_radius", 0.4, "obstacles whose bounding sphere is farther from the controlled point are "
      "culled; 0 = never", "m", (0.0, 10.0), live=True, group="controller"),
    P("influence_band", 0.1, "culled obstacles fade out smoothly over this band inside influence_radius", "m",
      (0.001, 10.0), live=True, group="controller"),
    P("obstacle_budget", 16, "the most obstacles a tick considers, nearest first (the coupling's and the "
      "barrier's rows: each also has one copy per arm point); more within reach and the movement brakes "
      "until they leave", "", (1, 1000), live=True, group="controller"),
    P("max_obstacle_size", 5.0, "an obstacle whose bounding sphere is wider than this is refused (no real "
      "obstacle is; a marker's scale in the wrong unit is)", "m", (0.01, 1000.0), live=True, group="controller"),
    P("cartesian_output_rate_hz", 100.0, "rate of setpoint_pose (PoseStamped) and setpoint_twist (TwistStamped), for "
      "Cartesian stacks (MoveIt Servo, cartesian_motion_controller): every n-th setpoint, n = rate_hz / this; "
      "0 = off", "Hz", (0.0, 2000.0)),
    P("status_rate_hz", 10.0, "status rate (also at once on a change of mode)", "Hz", (0.1, 100.0), live=True),
    P("markers_rate_hz", 5.0, "~/markers rate; 0 = off", "Hz", (0.0, 100.0), live=True),
    P("goal_tolerance", 0.002, "a movement is over once its phase is and the setpoint is this close to the goal "
      "and slower than settle_speed", "m", (1e-6, 0.1), live=True, group="controller"),
    P("settle_speed", 0.005, "the speed below which a movement at its goal is over", "m/s", (1e-6, 1.0), live=True,
      group="controller"),
    P("max_dt", 0.02, "a longer gap between ticks is integrated as this (a stalled loop does not jump the "
      "setpoint)", "s", (1e-4, 1.0), live=True, group="controller"),
    *POINTS_PARAMETERS,
    FRAME_ID,
)


@config_dataclass(CONTROLLER, group="controller")
class ControllerConfig:
    """The controller core's settings: the fields, defaults and per-field rules are the
    ``controller`` entries of ``CONTROLLER``; ``validate`` adds the rules across fields."""

    def __setattr__(self, name, value):
        # a version the controller compares to know when to re-pack its arrays
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_version", getattr(self, "_version", 0) + 1)

    def validate(self) -> "ControllerConfig":
        """Each field coerced to its entry's type and checked against its range, then the
        rules that tie fields together; ``ValueError`` with the reason."""
        check_fields(self, self.PARAMETERS)
        if 0 < self.influence_radius < self.influence_band:
            raise ValueError("influence_band must not exceed influence_radius")
        if not np.all(np.asarray(self.workspace_min) < np.asarray(self.workspace_max)):
            raise ValueError("workspace_min must be below workspace_max on every axis")
        if len(self.tool_point_offsets) != len(self.tool_point_radii):
            raise ValueError("tool_point_offsets and tool_point_radii must have one length")
        if float(np.linalg.norm(self.tool_axis)) < 1e-6:
            raise ValueError("tool_axis must not be zero")
        if float(np.linalg.norm(self.tool_orientation)) < 0.5:
            raise ValueError("tool_orientation must be a unit quaternion (x, y, z, w)")
        return self


#: The controlled point alone avoids: no link rows, no tool points (the whole arm's avoidance off
#: in the controller).
POINT_ONLY = {"arm_rows": False, "tool_point_offsets": [], "tool_point_radii": []}
