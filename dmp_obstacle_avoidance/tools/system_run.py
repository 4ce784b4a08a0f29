"""The whole system on one scenario: ``iiwa_sim``, ``dmp_controller`` and
``obstacle_scenario`` as separate processes, a recorder (``ros.recorder``) in this process.
With ``bridge``, four: ``arm_bridge`` turns the setpoints into joint commands and
``iiwa_sim`` takes them as a ros2_control arm would (``command_interface: joint``).

``DemoSystem`` starts the nodes with their YAML files (``ProcessSupervisor``),
waits until each is up *on its topics* (ee_state from the sim, status from the
controller, scenario_time from the scenario), records every topic as raw CDR
(no deserialisation on the hot path: a 1 kHz recorder competes with the nodes
for two cores), and stops them on exit. ``run_scenario`` drives one run and
returns a ``DemoResult``; ``write_outputs`` writes the report, plots and a
rosbag2 (rosbags, MCAP) that replays the run.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.common.paths import config_path
from dmp_obstacle_avoidance.geometry.scenes import Scene, load_scene, scenario_path
from dmp_obstacle_avoidance.ros.recorder import TOPICS, Recorder
from dmp_obstacle_avoidance.tools.supervisor import ProcessSupervisor, executable, wait_for

#: What ``analyse`` needs.
ANALYSED_TOPICS = ("/ee_state", "/status", "/clearance", "/contacts", "/obstacle_scenario/scenario_time",
                   "/iiwa_sim/status")
#: learnt / hand_tuned: that coupling with the collision barrier (the shipped controller uses learnt);
#: barrier: no coupling, the barrier alone; none: nothing avoids (to see the scene collide)
COUPLINGS = ("learnt", "hand_tuned", "barrier", "none")


class SystemRunError(RuntimeError):
    """The system did not come up or a node died: the message says which and shows its log."""


DemoError = SystemRunError  # compatibility: the name before ``dmp-oa demo``'s error got its own


def ros_environment(domain: Optional[int] = None) -> dict:
    """This environment on its own DDS domain, discovery and traffic limited to this host."""
    env = dict(os.environ)
    if domain is None:
        domain = int(env.get("ROS_DOMAIN_ID", 100 + os.getpid() % 100))
    env["ROS_DOMAIN_ID"] = str(domain)
    # A publish must never block the control loop: with synchronous publication a SIGKILLed peer
    # left the controller's main thread blocked inside Publisher.publish (py-spy) for seconds.
    # Asynchronous publication queues the sample and a Fast DDS thread sends it.
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")
    if "FASTRTPS_DEFAULT_PROFILES_FILE" not in env:
        # UDP on 127.0.0.1 alone and writers that wait at most 2 ms (config/fastdds_profile.xml). The
        # profile is the localhost restriction: LOCALHOST would make rmw_fastrtps add its shared-memory
        # transport, whose ports a SIGKILLed peer can leave locked (docs/architecture.md).
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_path("fastdds_profile.xml"))
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    else:  # the caller's own Fast DDS profile: discovery stays on the host unless told otherwise
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def controller_overrides(coupling: str, movement_duration: float) -> List[str]:
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    params = {"movement_duration": movement_duration, "status_rate_hz": 50.0}
    if coupling != "learnt":
        params["use_learnt_model"] = False
    if coupling in ("none", "barrier"):
        params["gamma"] = [0.0, 0.0, 0.0]
    if coupling == "none":
        params["barrier"] = False
    args = []
    for key, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ["-p", f"{key}:={text}"]
    return args


class DemoSystem:
    """The three nodes as processes plus the recorder; a context manager."""

    def __init__(self, scenario: str, coupling: str = "learnt", log_dir: Path = Path("out/demo/logs"),
                 domain: Optional[int] = None, controller_args: Sequence[str] = (),
                 sim_args: Sequence[str] = (), approach_time: float = 15.0,
                 topics: Optional[Sequence[str]] = None, bridge: bool = False, bridge_args: Sequence[str] = (),
                 camera: bool = False):
        self.scenario_file = scenario_path(scenario)
        self.scene: Scene = load_scene(self.scenario_file)
        self.coupling = coupling
        self.env = ros_environment(domain)
        self.domain = int(self.env["ROS_DOMAIN_ID"])
        self.supervisor = ProcessSupervisor(self.env, log_dir)
        self.bridge = bridge
        self.camera = camera
        joint_mode = ["-p", "command_interface:=joint"] if bridge else []
        # camera: the scene reaches the controller through the simulated depth camera alone
        camera_sim = ["-p", "camera:=true"] if camera else []
        camera_controller = ["-p", "use_points:=true", "-p", "use_markers:=false"] if camera else []
        camera_scenario = ["-p", "sensor_only:=true"] if camera else []
        self.commands = {
            "iiwa_sim": [executable("iiwa_sim"), "--ros-args", "--params-file", str(config_path("iiwa_sim.yaml")),
                         *joint_mode, *camera_sim, *sim_args],
            "dmp_controller": [executable("dmp_controller"), "--ros-args", "--params-file",
                               str(config_path("controller.yaml")),
                               *controller_overrides(coupling, self.scene.duration), *camera_controller,
                               *controller_args],
            "obstacle_scenario": [executable("obstacle_scenario"), "--ros-args", "--params-file",
                                  str(config_path("obstacle_scenario.yaml")), "-p",
                                  f"scenario:={self.scenario_file}", "-p", f"approach_time:={approach_time}",
                                  *camera_scenario],
        }
        if bridge:
            self.commands["arm_bridge"] = [executable("arm_bridge"), "--ros-args", "--params-file",
                                           str(config_path("arm_bridge.yaml")), *bridge_args]
        self.recorder: Optional[Recorder] = None
        self.graph: Dict[str, dict] = {}
        # fewer topics, less recorder load on the two cores the nodes share (tests need no joint_states)
        self.topics = TOPICS if topics is None else {name: TOPICS[name] for name in topics}

    # ------------------------------------------------------------ life cycle
    def __enter__(self):
        try:
            self.recorder = Recorder(self.domain, self.topics)
            for name in ("iiwa_sim", "arm_bridge", "dmp_controller"):
                if name in self.commands:
                    self.supervisor.start(name, self.commands[name])
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        self.supervisor.close()
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None

    def start_scenario(self):
        self.supervisor.start("obstacle_scenario", self.commands["obstacle_scenario"])

    def check_alive(self):
        for child in self.supervisor.children.values():
            if not child.alive:
                raise SystemRunError(f"{child.name} exited with code {child.process.returncode}; its log "
                                f"({child.log_path}):\n{child.log_tail()}")

    def wait_ready(self, topics: Dict[str, str], timeout: float = 60.0):
        """Each ``topic`` (-> the node that publishes it) has a message within ``timeout`` s."""
        start = time.monotonic_ns()

        def ready():
            self.check_alive()
            return all(self.recorder.newest(topic) >= start for topic in topics)

        if not wait_for(ready, timeout, poll=lambda: self.recorder.spin(0.02)):
            missing = [f"{node} ({topic})" for topic, node in topics.items() if self.recorder.since(topic, start) == 0]
            logs = "\n".join(f"--- {c.name}:\n{c.log_tail(8)}" for c in self.supervisor.children.values())
            raise SystemRunError(f"not ready after {timeout:.0f} s: no message from {', '.join(missing)}\n{logs}")

    def spin_until(self, predicate, timeout: float) -> bool:
        """Record until ``predicate()`` (no liveness check: for runs that kill a node on purpose)."""
        return wait_for(predicate, timeout, poll=lambda: self.recorder.spin(0.005))

    def scenario_time(self) -> float:
        msg = self.recorder.latest("/obstacle_scenario/scenario_time")
        return -1.0 if msg is None else float(msg.data)

    def movement_over(self) -> bool:
        """The controller's latest status says its movement ended (not moving, not paused)."""
        msg = self.recorder.latest("/status")
        mode = next((kv.value for kv in msg.values if kv.key == "mode"), None) if msg is not None else None
        return mode not in (None, "moving", "paused")

    def run(self, settle: float = 2.0, timeout: float = 120.0, progress: Callable[[str], None] = None,
            overtime: float = 20.0):
        """Start the scenario and record until ``settle`` s after its movement should
        have ended -- and, on a machine so busy that the movement took longer (a
        slower loop, pauses for a stale state), until the controller reports it
        over, at most ``overtime`` s more."""
        say = progress or (lambda message: None)
        nodes = {"/ee_state": "iiwa_sim", "/status": "dmp_controller"}
        if self.bridge:
            nodes["/arm_bridge/status"] = "arm_bridge"
        self.wait_ready(nodes)
        say(f"{', '.join(nodes.values())} are up; starting obstacle_scenario")
        self.start_scenario()
        self.wait_ready({"/obstacle_scenario/scenario_time": "obstacle_scenario"})
        end_time = self.scene.duration + settle
        started = {"said": False, "late": False}

        def done():
            self.check_alive()
            t = self.scenario_time()
            if t >= 0 and not started["said"]:
                started["said"] = True
                say(f"the arm is at the start: scenario {self.scene.name} runs for {end_time:.1f} s")
            if t < end_time:
                return False
            if self.movement_over() or t >= end_time + overtime:
                return True
            if not started["late"]:
                started["late"] = True
                say("the movement is still running (a busy machine): waiting for it to end")
            return False

        if not wait_for(done, timeout, poll=lambda: self.recorder.spin(0.02)):
            raise SystemRunError(f"scenario {self.scene.name} did not finish within {timeout:.0f} s "
                            f"(scenario time {self.scenario_time():.2f} s)")
        # the nodes' topics and services as discovery saw them, while every node still runs
        self.graph = {name: self.recorder.node_graph(name) for name in self.commands}


# ------------------------------------------------------------------ analysis
@dataclass
class DemoResult:
    scenario: str
    coupling: str
    goal: np.ndarray
    t: np.ndarray                 # ee_state receive times, s, scenario time
    ee: np.ndarray                # (T, 3)
    clearance_t: np.ndarray
    clearance: np.ndarray         # arm-obstacle clearance, m (finite samples only)
    coupling_t: np.ndarray
    coupling_norm: np.ndarray
    nominal: np.ndarray           # (N, 3) the DMP's path without coupling
    contacts: int
    goal_error: float
    min_clearance: float
    reached_at: float             # s after scenario start; nan if never within 1 cm
    loop: Dict[str, str] = field(default_factory=dict)
    stale_events: int = 0
    obstacles: list = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.contacts == 0 and self.goal_error < 0.01 and self.min_clearance > 0.0

    def summary_row(self) -> dict:
        return {"scenario": self.scenario, "coupling": self.coupling, "success": self.success,
                "goal_error_mm": round(1000 * self.goal_error, 2),
                "min_clearance_mm": round(1000 * self.min_clearance, 1) if np.isfinite(self.min_clearance) else None,
                "contacts": self.contacts,
                "reached_s": None if not np.isfinite(self.reached_at) else round(self.reached_at, 2),
                # the loop statistics of the scenario's movement, from its start (controller status)
                "rate_hz": self.loop.get("movement_rate_hz"), "period_p99_ms": self.loop.get("period_p99_ms"),
                "missed_ticks": self.loop.get("missed_ticks"), "overruns": self.loop.get("overruns"),
                "stale_events": self.stale_events}


def nominal_path(scene: Scene, coupling: str, dt: float = 0.002) -> np.ndarray:
    """What the controller's DMP does from start to goal without any coupling."""
    from dmp_obstacle_avoidance.dmp import DMP
    from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model_file
    dmp = None
    if coupling == "learnt" and default_model_path().is_file():
        dmp, _ = load_model_file(default_model_path())
    dmp = dmp or DMP.minimum_jerk(1.0)
    return dmp.rollout(dt=dt, y0=scene.start, goal=scene.goal, tau=scene.duration,
                       duration=1.5 * scene.duration).y


def analyse(system: DemoSystem) -> DemoResult:
    rec, scene = system.recorder, system.scene
    times = rec.decoded("/obstacle_scenario/scenario_time")
    started = [(t, m.data) for t, m in times if m.data >= 0]
    t0 = started[0][0] - started[0][1] if started else (times[0][0] if times else 0.0)
    ee = rec.decoded("/ee_state")
    t = np.array([s for s, _ in ee]) - t0
    y = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, m in ee])
    clearance = [(s - t0, m.data) for s, m in rec.decoded("/clearance") if np.isfinite(m.data) and s >= t0]
    status = [(s - t0, {kv.key: kv.value for kv in m.values}) for s, m in rec.decoded("/status")]
    after = [(s, v) for s, v in status if s >= 0]
    contacts = max([m.data for s, m in rec.decoded("/contacts") if s >= t0] or [0])
    goal_error = float(np.linalg.norm(y[-1] - scene.goal)) if len(y) else float("inf")
    moving = t >= 0
    near = np.linalg.norm(y - scene.goal, axis=1) < 0.01
    reached = float("nan")
    if np.any(near & moving):
        far_after = np.nonzero(moving & ~near)[0]
        first = np.nonzero(near & moving & (np.arange(len(t)) > (far_after[-1] if len(far_after) else -1)))[0]
        reached = float(t[first[0]]) if len(first) else float("nan")
    stale = sum(1 for (_, a), (_, b) in zip(after, after[1:])
                if b.get("stale_ee_state") == "true" and a.get("stale_ee_state") != "true")
    # each obstacle drawn where it came closest to the executed path
    obstacles = []
    for timed in scene.obstacles:
        best = None
        for ti, yi in zip(t[moving][::20], y[moving][::20]):
            ob = timed.at(ti)
            if ob is not None:
                d = float(ob.signed_distance(yi))
                if best is None or d < best[0]:
                    best = (d, ob)
        if best is not None:
            obstacles.append(best[1])
    return DemoResult(
        scenario=scene.name, coupling=system.coupling, goal=scene.goal, t=t, ee=y,
        clearance_t=np.array([c[0] for c in clearance]), clearance=np.array([c[1] for c in clearance]),
        coupling_t=np.array([s for s, _ in after]),
        coupling_norm=np.array([float(v.get("coupling_norm", "nan")) for _, v in after]),
        nominal=nominal_path(scene, system.coupling), contacts=int(contacts), goal_error=goal_error,
        min_clearance=float(min((c[1] for c in clearance), default=float("inf"))), reached_at=reached,
        loop=status[-1][1] if status else {}, stale_events=stale, obstacles=obstacles)


def write_outputs(result: DemoResult, system: DemoSystem, out: Path, bag: bool = True) -> Path:
    from dmp_obstacle_avoidance.tools import plotting
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    moving = result.t >= -0.5
    plotting.plot_paths(out / "path.png", runs={"nominal DMP (no coupling)": result.nominal,
                                                f"executed end effector ({result.coupling})": result.ee[moving]},
                        obstacles=result.obstacles, title=f"{result.scenario}: executed path on the iiwa")
    plotting.plot_clearance(out / "clearance.png", {"arm-obstacle clearance": (result.clearance_t, result.clearance)},
                            extra={"|C_t|": (result.coupling_t, result.coupling_norm)},
                            extra_label="coupling |C_t| [m/s^2]")
    bag_path = system.recorder.write_bag(out / "bag") if bag else None
    row = result.summary_row()
    lines = [f"# Demo: {result.scenario}", "",
             f"Scenario file: `{system.scenario_file}`  ",
             f"Coupling: {result.coupling}; nodes: iiwa_sim, dmp_controller, obstacle_scenario"
             f"{', arm_bridge (iiwa_sim on joint commands)' if system.bridge else ''}"
             f"{'; obstacles through the depth camera only' if system.camera else ''} "
             f"(separate processes, ROS_DOMAIN_ID {system.domain})", "",
             f"**{'Success' if result.success else 'FAILED'}**: goal error {row['goal_error_mm']} mm, "
             f"minimum arm clearance {row['min_clearance_mm']} mm, contacts {result.contacts}, "
             f"reached the goal {row['reached_s']} s after the scenario started.", "",
             "| measure | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in row.items()]
    lines += ["", "## Controller loop during the movement (from its start; last status)", "",
              "| key | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in result.loop.items()
              if k in ("backend", "movement_rate_hz", "movement_ticks", "period_median_ms", "period_p99_ms",
                       "missed_ticks", "overruns", "pauses", "total_missed_ticks", "limits_hit", "refused")]
    lines += ["", "![path](path.png)", "", "![clearance](clearance.png)", ""]
    if bag_path is not None:
        lines += [f"Recording: `{bag_path.name}/` (rosbag2, MCAP): `ros2 bag play {bag_path}`", ""]
    (out / "report.md").write_text("\n".join(lines))
    return out / "report.md"


def run_scenario(scenario: str, out: Path, coupling: str = "learnt", bag: bool = True,
                 domain: Optional[int] = None, progress: Callable[[str], None] = None,
                 timeout: float = 120.0, bridge: bool = False, camera: bool = False) -> DemoResult:
    say = progress or (lambda message: None)
    out = Path(out)
    with DemoSystem(scenario, coupling, log_dir=out / "logs", domain=domain, bridge=bridge, camera=camera) as system:
        nodes = "iiwa_sim (joint commands), arm_bridge and dmp_controller" if bridge else "iiwa_sim and dmp_controller"
        if camera:
            nodes += ", obstacles through iiwa_sim's depth camera only"
        say(f"{system.scene.name}: starting {nodes} ({coupling} coupling, ROS_DOMAIN_ID {system.domain})")
        system.run(timeout=timeout, progress=say)
        system.supervisor.stop_all()
        result = analyse(system)
        write_outputs(result, system, out, bag=bag)
    return result
