"""One declarative parameter table per node: name, type, default, range,
unit, description, and whether a change at run time takes effect (``live``)
or needs a restart.

The nodes build their ROS parameter descriptors and their core configs from
these tables; the shipped ``config/<node>.yaml`` files hold exactly these
defaults (a test compares them), so ``ros2 run`` without a params file runs
the same system as the YAML; ``docs/parameters.md`` is generated from them
(``dmp-oa params --markdown``). Plain Python: no rclpy here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

from dmp_obstacle_avoidance.sim.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET


@dataclass(frozen=True)
class Parameter:
    name: str
    default: Any
    description: str
    unit: str = ""
    range: Optional[Tuple[float, float]] = None   # numbers, or every element of a list
    choices: Optional[Sequence[str]] = None       # strings
    length: Optional[int] = None                  # lists
    live: bool = False                            # takes effect when set at run time
    read_only: bool = False

    @property
    def type_name(self) -> str:
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, list):
            return f"double[{self.length}]" if self.length else "double[]"
        return type(self.default).__name__.replace("str", "string").replace("float", "double")

    def check(self, value) -> Optional[str]:
        """A reason ``value`` is refused, or ``None``."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f"{self.name} must be true or false, got {value!r}"
        if isinstance(self.default, list):
            try:
                values = [float(v) for v in value]
            except (TypeError, ValueError):
                return f"{self.name} must be a list of numbers, got {value!r}"
            if self.length is not None and len(values) != self.length:
                return f"{self.name} must have {self.length} elements, got {len(values)}"
            if not all(math.isfinite(v) for v in values):
                return f"{self.name} must be finite, got {list(value)}"
            if self.range is not None and any(not (self.range[0] <= v <= self.range[1]) for v in values):
                return f"{self.name} elements must be in [{self.range[0]}, {self.range[1]}], got {list(value)}"
            return None
        if isinstance(self.default, str):
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"{self.name} must be one of {list(self.choices)}, got {value!r}"
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{self.name} must be a number, got {value!r}"
        if not math.isfinite(float(value)):
            return f"{self.name} must be finite, got {value!r}"
        if self.range is not None and not (self.range[0] <= value <= self.range[1]):
            return f"{self.name} must be in [{self.range[0]}, {self.range[1]}], got {value!r}"
        return None


def _table(*parameters: Parameter) -> Dict[str, Parameter]:
    return {p.name: p for p in parameters}


P = Parameter

#: Shared by the two nodes with a fixed-rate loop.
CPU_NICE = P("cpu_nice", -10, "process niceness requested at start-up: a control loop must not share the CPU "
             "equally with batch work (as ros2_control raises its loop's priority); needs root or "
             "CAP_SYS_NICE, else a warning and the inherited priority", "", (-20, 19))
FRAME_ID = P("frame_id", "world", "frame of every message", read_only=True)

#: ``dmp_controller``; the names shared with ``ControllerConfig`` have its defaults.
CONTROLLER = _table(
    P("rate_hz", 1000.0, "control rate", "Hz", (10.0, 2000.0)),
    P("executor", "events", "rclpy executor: single | events (events keeps 1 kHz beside other nodes)",
      choices=("single", "events")),
    CPU_NICE,
    P("backend", "compiled", "moving tick: compiled (numba kernel) | numpy (the reference)",
      choices=("compiled", "numpy")),
    P("model_file", "", "learnt coupling model (.npz); empty = the default model (use_learnt_model)"),
    P("use_learnt_model", True, "model_file empty: the default learnt model; false: hand-tuned only"),
    P("untrained_shapes", "hand_tuned", "obstacles of shapes the model was not trained on: hand_tuned | model",
      choices=("hand_tuned", "model")),
    P("movement_duration", 2.0, "tau of a new movement", "s", (0.1, 60.0), live=True),
    P("default_goal", [0.5, 0.3, 0.5], "goal of ~/start (world)", "m", (-2.0, 2.0), length=3, live=True),
    P("gamma", [4000.0, 4000.0, 40.0], "hand-tuned gamma_1..3 (eq. 5.1b)", "", (0.0, 1e6), length=3),
    P("k", 2.0, "hand-tuned distance decay k", "1/m", (0.0, 100.0)),
    P("beta", 20.0 / math.pi, "hand-tuned angular decay beta", "1/rad", (0.0, 100.0)),
    P("coupling_max", 100.0, "clamp on |C_t|; 0 = none", "m/s^2", (0.0, 1e6), live=True),
    P("project_orthogonal", True, "project C_t orthogonal to ydot (ch. 6 convergence)", live=True),
    P("feature_source", "dmp", "state the features see: dmp | measured", choices=("dmp", "measured"), live=True),
    P("phase_stop_gain", 0.0, "phase stopping alpha (eq. 3.2); 0 = off", "1/m^2", (0.0, 1e6), live=True),
    P("max_velocity", 1.0, "setpoint speed limit", "m/s", (0.01, 10.0), live=True),
    P("max_acceleration", 10.0, "setpoint acceleration limit", "m/s^2", (0.1, 200.0), live=True),
    P("max_jerk", 1000.0, "limit on the setpoint acceleration's change (an obstacle appearing, the "
      "coupling switching on); 0 = none", "m/s^3", (0.0, 1e6), live=True),
    P("barrier", True, "collision barrier on the acceleration: the setpoint stays outside every inflated "
      "obstacle whatever the coupling does (control/barrier.py)", live=True),
    P("barrier_margin", 0.005, "distance the barrier keeps beyond the inflated surface", "m", (0.0, 0.5),
      live=True),
    P("barrier_k0", 100.0, "barrier gain k0 of h'' + k1 h' + k0 h >= 0 (lambda^2)", "1/s^2", (0.0, 1e5),
      live=True),
    P("barrier_k1", 20.0, "barrier gain k1 (2 lambda)", "1/s", (0.0, 1e3), live=True),
    P("barrier_slide", 1.0, "share of the push the barrier blocks that becomes sliding along the obstacle "
      "(towards the goal; no deadlock behind an obstacle); 0 = the plain projection", "", (0.0, 10.0), live=True),
    P("barrier_curvature", True, "the barrier's condition keeps the curvature term u^T (Hess d) u of h'' (exact "
      "for convex obstacles: the point may curve round an obstacle as its surface curves away) for the "
      "controlled point and the tool points, which move with it; false = n . a alone, sufficient, but it "
      "flings the point off along each tangent", live=True),
    P("barrier_slowdown", 1.0, "the DMP's tau is multiplied by this while the barrier changes the command "
      "(temporal coupling: a slower DMP pulls the point back onto its path more gently once the barrier "
      "lets go, and its phase waits while the point goes round; but the movement's timing departs from the "
      "demonstrations'); 1 = off", "", (1.0, 10.0), live=True),
    P("barrier_slowdown_correction", 0.0, "the barrier's change of the commanded acceleration at which the "
      "slow-down is full (a smaller change slows in proportion, so a barrier that barely acts keeps the "
      "movement's timing); 0 = full at any change", "m/s^2", (0.0, 100.0), live=True),
    P("barrier_slowdown_return", 0.1, "time constant of tau's return to nominal once the barrier lets go",
      "s", (0.001, 10.0), live=True),
    P("workspace_min", [-0.9, -0.9, 0.05], "workspace box lower corner", "m", (-5.0, 5.0), length=3, live=True),
    P("workspace_max", [0.9, 0.9, 1.2], "workspace box upper corner", "m", (-5.0, 5.0), length=3, live=True),
    P("ee_timeout", 0.05, "pause the movement when ee_state is older (the setpoint brakes to rest at "
      "max_acceleration; the same movement resumes with fresh states)", "s", (0.001, 10.0), live=True),
    P("obstacle_timeout", 0.0, "drop obstacles not refreshed within this; 0 = keep", "s", (0.0, 3600.0),
      live=True),
    P("retarget_radius", 0.1, "a new goal this close retargets the running movement; farther: a new movement",
      "m", (0.0, 10.0), live=True),
    P("obstacle_inflation", 0.04, "grow obstacles by the tool's radius: the coupling avoids a point "
      "(the iiwa flange reaches ~4 cm beyond the controlled point)", "m", (0.0, 0.5), live=True),
    P("tool_point_offsets", [0.02, 0.04, 0.06, 0.08, 0.10], "the tool and wrist as spheres along the tool axis: their "
      "centres' distances from the controlled point towards the wrist (the coupling and the barrier keep "
      "each clear through the controlled point; defaults: the iiwa flange and wrist)", "m", (-1.0, 1.0),
      live=True),
    P("tool_point_radii", [0.045, 0.055, 0.063, 0.065, 0.07], "radius of each tool point (as many as tool_point_offsets)",
      "m", (0.0, 0.5), live=True),
    P("tool_axis", [0.0, 0.0, -1.0], "tool axis in the end-effector frame, from the controlled point towards "
      "the wrist", "", (-1.0, 1.0), length=3, live=True),
    P("tool_orientation", [0.0, 1.0, 0.0, 0.0], "end-effector orientation (x, y, z, w) assumed until ee_state "
      "brings one", "", (-1.0, 1.0), length=4, live=True),
    P("tool_points_coupling", False, "the coupling term acts on the tool points too (the barrier always does)",
      live=True),
    P("forearm_point_offsets", [0.0, 0.16], "the forearm as spheres from the wrist towards the elbow "
      "(placed by a planar elbow-up model: shoulder, upper_arm_length, forearm_length; defaults: the iiwa)",
      "m", (0.0, 1.0), live=True),
    P("forearm_point_radii", [0.07, 0.07], "radius of each forearm point", "m", (0.0, 0.5), live=True),
    P("housing_point_offsets", [-0.02, 0.03, 0.08], "the wrist joint's housing beside the forearm (the iiwa's "
      "link 5 carries joint 6 on one side) as spheres: placed as the forearm points at these distances from "
      "the wrist towards the elbow, then housing_sideways along the wrist joint's axis", "m", (-1.0, 1.0),
      live=True),
    P("housing_point_radii", [0.055, 0.055, 0.055], "radius of each housing point", "m", (0.0, 0.5), live=True),
    P("housing_sideways", 0.045, "the housing points' distance along the wrist joint's axis (tool axis x "
      "towards the elbow)", "m", (-1.0, 1.0), live=True),
    P("wrist_offset", 0.13, "the wrist centre's distance up the tool axis from the controlled point", "m",
      (0.0, 1.0), live=True),
    P("shoulder", [0.0, 0.0, 0.36], "the shoulder (the arm's second joint) in the world", "m", (-5.0, 5.0),
      length=3, live=True),
    P("upper_arm_length", 0.42, "shoulder to elbow", "m", (0.0, 2.0), live=True),
    P("forearm_length", 0.40, "elbow to wrist", "m", (0.0, 2.0), live=True),
    P("influence_radius", 0.4, "obstacles whose bounding sphere is farther from the controlled point are "
      "culled; 0 = never", "m", (0.0, 10.0), live=True),
    P("influence_band", 0.1, "culled obstacles fade out smoothly over this band inside influence_radius", "m",
      (0.001, 10.0), live=True),
    P("obstacle_budget", 16, "the most obstacles a tick considers, nearest first (the coupling's and the "
      "barrier's rows: each also has one copy per arm point); more within reach and the movement brakes "
      "until they leave", "", (1, 1000), live=True),
    P("max_obstacle_size", 5.0, "an obstacle whose bounding sphere is wider than this is refused (no real "
      "obstacle is; a marker's scale in the wrong unit is)", "m", (0.01, 1000.0), live=True),
    P("status_rate_hz", 10.0, "status rate (also at once on a change of mode)", "Hz", (0.1, 100.0), live=True),
    P("markers_rate_hz", 5.0, "~/markers rate; 0 = off", "Hz", (0.0, 100.0), live=True),
    FRAME_ID,
)

#: ``iiwa_sim``.
IIWA_SIM = _table(
    P("physics_rate_hz", 1000.0, "physics steps per simulated second", "Hz", (100.0, 5000.0)),
    P("executor", "events", "rclpy executor: single | events (events: a third of the CPU of single here)",
      choices=("single", "events")),
    CPU_NICE,
    P("publish_rate_hz", 250.0, "ee_state rate; the node's timer runs at it and steps the physics in "
      "batches (a callback per physics step costs most of the node's CPU)", "Hz", (1.0, 5000.0)),
    P("joint_states_rate_hz", 100.0, "joint_states rate (visualisation)", "Hz", (0.0, 5000.0), live=True),
    P("clearance_rate_hz", 100.0, "clearance / contacts rate", "Hz", (1.0, 1000.0), live=True),
    P("clearance_max_distance", 0.2, "clearance is searched this far; farther obstacles report this value",
      "m", (0.01, 5.0), live=True),
    P("realtime_factor", 1.0, "simulated seconds per wall second", "", (0.1, 20.0)),
    P("publish_clock", False, "publish the simulated time on /clock (for use_sim_time)"),
    P("command_timeout", 0.05, "hold the last joint position when setpoints are older (like MoveIt Servo)",
      "s", (0.001, 10.0), live=True),
    P("obstacle_timeout", 0.0, "drop obstacles not refreshed within this; 0 = keep", "s", (0.0, 3600.0),
      live=True),
    P("kp", 400.0, "computed-torque position gain", "1/s^2", (1.0, 1e5), live=True),
    P("kd", 40.0, "computed-torque velocity gain", "1/s", (0.1, 1e3), live=True),
    P("ik_position_gain", 50.0, "IK task-space position gain", "1/s", (0.0, 1e3), live=True),
    P("ik_posture_gain", 2.0, "IK null-space posture gain", "1/s", (0.0, 100.0), live=True),
    P("ik_damping", 1e-3, "IK damped least squares lambda^2", "", (1e-9, 1.0), live=True),
    P("q_init", list(DEFAULT_Q), "initial joint configuration", "rad", (-3.1, 3.1), length=7),
    P("orientation", list(DOWN), "end-effector orientation held by the IK (x, y, z, w)", "", (-1.0, 1.0),
      length=4),
    P("tool_offset", list(FLANGE_TOOL_OFFSET), "tool point in the lbr_iiwa_link_7 frame (the flange face: link 7 "
      "ends 4.8 cm past its frame)", "m", (-0.5, 0.5), length=3),
    P("reach", 0.95, "setpoints farther from the shoulder are refused", "m", (0.1, 1.3), live=True),
    P("link_avoidance", True, "whole-arm avoidance: the IK pushes the upper arm and forearm away from obstacles "
      "in the null space of the end-effector task (sim/link_avoidance.py)", live=True),
    P("link_avoidance_influence", 0.12, "link clearance below which the push starts", "m", (0.001, 1.0),
      live=True),
    P("link_avoidance_max_speed", 0.5, "push speed of a link point at contact", "m/s", (0.0, 5.0), live=True),
    FRAME_ID,
)

#: ``obstacle_scenario``.
OBSTACLE_SCENARIO = _table(
    P("scenario", "sphere_mid_motion", "scenario name (config/scenarios/<name>.yaml) or a YAML path"),
    P("approach_time", 10.0, "longest wait for the arm to reach the scenario start", "s", (0.0, 120.0)),
    P("start_tolerance", 0.01, "the scenario begins once ee_state is this close to the start, at rest", "m",
      (0.0001, 1.0)),
    P("rate_hz", 50.0, "republish rate while obstacles move", "Hz", (1.0, 1000.0)),
    P("republish_period", 0.5, "re-send goal and scene this often: volatile subscribers that joined late get "
      "them too", "s", (0.05, 60.0), live=True),
    FRAME_ID,
)

TABLES = {"dmp_controller": CONTROLLER, "iiwa_sim": IIWA_SIM, "obstacle_scenario": OBSTACLE_SCENARIO}


def defaults(table: Dict[str, Parameter]) -> dict:
    return {name: (list(p.default) if isinstance(p.default, list) else p.default) for name, p in table.items()}


def markdown(node: str) -> str:
    """The table of one node as Markdown (docs/parameters.md)."""
    rows = [f"### `{node}`", "", "| name | type | default | range | unit | live | description |",
            "|---|---|---|---|---|---|---|"]
    for p in TABLES[node].values():
        default = p.default if not isinstance(p.default, float) else f"{p.default:.6g}"
        span = f"[{p.range[0]:g}, {p.range[1]:g}]" if p.range else (" \\| ".join(p.choices) if p.choices else "")
        live = "read-only" if p.read_only else ("yes" if p.live else "restart")
        text = p.description.replace("|", "\\|")
        rows.append(f"| `{p.name}` | {p.type_name} | `{default}` | {span} | {p.unit} | {live} | {text} |")
    return "\n".join(rows) + "\n"


def load_parameter_file(path, node: str = "dmp_controller") -> dict:
    """The values of ``node`` in a ROS parameter YAML (``<node>: ros__parameters:``),
    over the table's defaults, each checked against the table; ``ValueError``
    with the reason for an unknown name or a refused value."""
    import yaml
    from pathlib import Path
    table = TABLES[node]
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the parameter file ({exc})") from None
    section = data.get(node, data.get("/" + node, {})) if isinstance(data, dict) else None
    given = section.get("ros__parameters", {}) if isinstance(section, dict) else None
    if not isinstance(given, dict):
        raise ValueError(f"{path}: no '{node}: ros__parameters:' mapping")
    values = defaults(table)
    for name, value in given.items():
        if name not in table:
            raise ValueError(f"{path}: {node} has no parameter {name!r}")
        if isinstance(table[name].default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        reason = table[name].check(value)
        if reason:
            raise ValueError(f"{path}: {reason}")
        values[name] = list(value) if isinstance(value, (list, tuple)) else value
    return values


def controller_setup(values: dict, model_file=None):
    """``(CouplingParameters, CouplingChoice, ControllerConfig)`` of a controller parameter set,
    as the node builds them; ``model_file`` overrides the set's ``model_file``."""
    from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
    if model_file:
        values = {**values, "model_file": str(model_file)}
    parameters = CouplingParameters.from_mapping(values)
    return parameters, build_coupling(parameters), controller_config(values)


def controller_config(values: dict):
    """The ``ControllerConfig`` of a controller parameter set (the table names it shares)."""
    from dmp_obstacle_avoidance.control.controller import ControllerConfig
    fields = ControllerConfig.__dataclass_fields__
    return ControllerConfig(**{name: (list(v) if isinstance(v, (list, tuple)) else v)
                               for name, v in values.items() if name in fields and name in CONTROLLER})


def sim_config(values: dict):
    """The ``SimConfig`` of an ``iiwa_sim`` parameter set."""
    from dmp_obstacle_avoidance.sim.ik import IKGains
    from dmp_obstacle_avoidance.sim.link_avoidance import LinkAvoidanceConfig
    from dmp_obstacle_avoidance.sim.simulator import SimConfig
    return SimConfig(q_init=list(values["q_init"]), orientation=list(values["orientation"]),
                     tool_offset=list(values["tool_offset"]), time_step=1.0 / values["physics_rate_hz"],
                     kp=values["kp"], kd=values["kd"], command_timeout=values["command_timeout"],
                     reach=values["reach"],
                     ik=IKGains(position_gain=values["ik_position_gain"], posture_gain=values["ik_posture_gain"],
                                damping=values["ik_damping"]),
                     link_avoidance=LinkAvoidanceConfig(enabled=values["link_avoidance"],
                                                        influence=values["link_avoidance_influence"],
                                                        max_speed=values["link_avoidance_max_speed"]))
