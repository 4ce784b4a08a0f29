"""The whole system: iiwa_sim, dmp_controller and obstacle_scenario as separate
processes over DDS (own ROS_DOMAIN_ID, localhost), recorded by ``DemoSystem``."""
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from dmp_obstacle_avoidance.tools.system_run import ANALYSED_TOPICS, DemoSystem, analyse
from ros_helpers import unique_domain



def _run(tmp_path, coupling, scenario="sphere_mid_motion", bridge=False, topics=ANALYSED_TOPICS, camera=False):
    """One run of the nodes: ``(DemoResult, the nodes' graph, the recorder's messages of ``topics``)``."""
    with DemoSystem(scenario, coupling, log_dir=tmp_path, domain=unique_domain(), topics=topics,
                    bridge=bridge, camera=camera) as system:
        system.run(timeout=120.0)
        system.supervisor.stop_all()
        return analyse(system), system.graph, {t: system.recorder.decoded(t) for t in topics}


_LEARNT = {}


def _learnt(tmp_path):
    """The learnt system run, shared by the tests that judge it (one run of the three nodes)."""
    if "result" not in _LEARNT:
        _LEARNT["result"], _LEARNT["graph"], _ = _run(tmp_path, "learnt")
    return _LEARNT["result"]


def _assert_same_clearance(run, reference: float):
    """Arm clearance within 1 cm of ``reference`` -- for a run the busy machine did not pause: a
    stale-state pause brakes the movement and resumes it later against the obstacle's timeline, a
    different path (measured beside two busy loops: 2.8 mm where the unpaused runs keep 27 mm, with
    success and no contact all the same). The outcome is asserted either way."""
    assert run.success and run.contacts == 0, run.summary_row()
    if not _paused(run):
        assert abs(run.min_clearance - reference) < 0.01, (run.min_clearance, reference)


def _paused(run) -> bool:
    """The movement paused for a stale ee_state or stale joint states (the controller's count)."""
    return run.stale_events > 0 or int(run.loop.get("pauses", "0") or 0) > 0


def _assert_graph(graph, settings):
    """The running nodes' topics and services, with their types, are the ones ``ros.interfaces``
    declares (and ``docs/ros_api.md`` lists)."""
    from dmp_obstacle_avoidance.ros.interfaces import expected_graph
    for node, seen in graph.items():
        assert seen == expected_graph(node, settings.get(node)), node


def test_the_three_nodes_have_the_documented_topics_and_services(tmp_path):
    _learnt(tmp_path)
    assert set(_LEARNT["graph"]) == {"iiwa_sim", "dmp_controller", "obstacle_scenario"}
    _assert_graph(_LEARNT["graph"], {})


def test_sphere_appearing_mid_motion_is_avoided_with_the_learnt_coupling(tmp_path):
    result = _learnt(tmp_path)
    assert len(result.clearance) > 100  # the sphere was there and measured for the whole movement
    assert result.contacts == 0
    assert result.min_clearance > 0.0
    assert result.goal_error < 0.01
    # and it did have to swerve: the executed path leaves the straight line by centimetres
    off_line = np.abs(result.ee[result.t >= 0][:, 2] - result.goal[2]).max()
    assert off_line > 0.03


def test_the_closed_loop_and_the_three_node_system_agree(tmp_path):
    """``dmp-oa simulate``'s loop (the same cores in simulated time, no ROS) and the three
    processes over DDS: the same outcome, and arm clearances within 1 cm."""
    from dmp_obstacle_avoidance.closed_loop.simulation import simulate_scene
    from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    system = _learnt(tmp_path)
    choice = build_coupling()
    closed = simulate_scene(load_scene(scenario_path("sphere_mid_motion")), choice.coupling, choice.dmp)
    assert closed.success == system.success
    assert closed.contact == (system.contacts > 0)
    assert abs(closed.goal_error - system.goal_error) < 0.01
    _assert_same_clearance(system, closed.min_clearance)


def test_the_same_scene_without_coupling_collides():
    """Without the coupling and the barrier the arm hits the scene's sphere: judged in the closed loop
    (the cores the nodes run, which agree with the three processes above), as ``coupling: none``
    configures the controller (no learnt model, gamma 0, barrier off)."""
    from dmp_obstacle_avoidance.closed_loop.simulation import simulate_scene
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    from dmp_obstacle_avoidance.coupling import CouplingModel
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    run = simulate_scene(load_scene(scenario_path("sphere_mid_motion")), CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)),
                         None, ControllerConfig(barrier=False))
    assert run.contact or run.min_clearance <= 0.0


def _status_after(system, topic, t_ns, predicate):
    """Receive time (s after ``t_ns``) of the first status on ``topic`` satisfying ``predicate``."""
    for stamp, msg in system.recorder.decoded(topic):
        if stamp * 1e9 >= t_ns and predicate({kv.key: kv.value for kv in msg.values}):
            return stamp - t_ns * 1e-9
    return None


@contextmanager
def _killed_while_moving(tmp_path, node: str):
    """The system mid-movement, ``node`` SIGKILLed, 1.5 s recorded after it: ``(system, kill time ns)``.
    Recording first and judging after matters: decoding while spinning delays the receive stamps."""
    with DemoSystem("sphere_mid_motion", "learnt", log_dir=tmp_path, domain=unique_domain(),
                    topics=ANALYSED_TOPICS + ("/joint_states",)) as system:
        system.wait_ready({"/ee_state": "iiwa_sim", "/status": "dmp_controller", "/iiwa_sim/status": "iiwa_sim"})
        system.start_scenario()
        assert system.spin_until(lambda: system.scenario_time() >= 0.3, 60.0), "the scenario did not start"
        # UDP alone between the nodes: a shared-memory port the killed node held locked would stall the
        # survivor's Fast DDS threads (config/fastdds_profile.xml); Fast DDS names its threads
        threads = {(Path("/proc") / str(child.process.pid) / "task" / tid / "comm").read_text().strip()
                   for child in system.supervisor.children.values()
                   for tid in os.listdir(Path("/proc") / str(child.process.pid) / "task")}
        assert any(t.startswith("dds.udp") for t in threads) and not any(t.startswith("dds.shm") for t in threads)
        killed = time.monotonic_ns()
        system.supervisor.kill(node)
        system.recorder.spin(1.5)
        yield system, killed


def _latest_status(system, topic) -> dict:
    msg = system.recorder.latest(topic)
    return {kv.key: kv.value for kv in msg.values} if msg is not None else {}


def test_killing_the_sim_makes_the_controller_hold_and_a_restart_resumes(tmp_path):
    with _killed_while_moving(tmp_path, "iiwa_sim") as (system, killed):
        # a busy machine may deliver late: record on until the controller says it is paused at rest
        system.spin_until(lambda: (lambda v: v.get("stale_ee_state") == "true" and v.get("mode") == "paused"
                                   and v.get("at_rest") == "true")(_latest_status(system, "/status")), 10.0)
        stale = _status_after(system, "/status", killed, lambda v: v["stale_ee_state"] == "true")
        holding = _status_after(system, "/status", killed,  # the movement paused, the setpoint at rest
                                lambda v: v["mode"] == "paused" and v["at_rest"] == "true")
        seen = [(round(t - killed * 1e-9, 3), v["mode"], v["reason"], v["ticks"]) for t, v in
                ((t, {kv.key: kv.value for kv in m.values}) for t, m in system.recorder.decoded("/status"))
                if t * 1e9 >= killed - 0.1e9][:12]
        # outcomes, not latencies (those are bench figures): the dead feed is seen, the movement pauses
        # and the setpoint comes to rest
        assert stale is not None and holding is not None, seen
        # and the surviving controller kept ticking through the kill: its own longest tick period of the
        # movement (a stall inside a publish to the dead peer once read about a second)
        after = [v for t, v in ((t, {kv.key: kv.value for kv in m.values})
                                for t, m in system.recorder.decoded("/status")) if t * 1e9 >= killed + 1.0e9]
        assert after and float(after[-1]["period_max_ms"]) < 500.0, seen

        # A restarted driver finds the arm where it stopped, not at q_init: at q_init this scene's
        # sphere (there from 0.5 s) holds the flange 1.1 cm deep, which once in ~70 runs kept the
        # restarted arm from the goal.
        stopped = system.recorder.latest("/joint_states").position
        restarted = time.monotonic_ns()
        system.supervisor.start("iiwa_sim", system.commands["iiwa_sim"] +
                                ["-p", "q_init:=[" + ",".join(f"{q:.6f}" for q in stopped) + "]"])
        goal = system.scene.goal

        def at_goal():  # one message decoded per check: cheap next to the 1 kHz stream
            if system.recorder.newest("/ee_state") < restarted:
                return False
            p = system.recorder.latest("/ee_state").pose.pose.position
            return np.linalg.norm([p.x - goal[0], p.y - goal[1], p.z - goal[2]]) < 0.01

        if not system.spin_until(at_goal, 60.0):
            p = system.recorder.latest("/ee_state").pose.pose.position
            last = {kv.key: kv.value for kv in system.recorder.latest("/status").values}
            sim = {kv.key: kv.value for kv in system.recorder.latest("/iiwa_sim/status").values}
            pytest.fail(f"the controller did not resume to the goal: ee at {[p.x, p.y, p.z]}, controller "
                        f"{last['mode']} ({last['reason']}, limits {last['limits_hit']}), sim {sim['mode']}")
        resumed = [v for t, v in ((t, {kv.key: kv.value for kv in m.values})
                                  for t, m in system.recorder.decoded("/status")) if t * 1e9 >= restarted]
        assert any(v["mode"] == "moving" for v in resumed)
        # the same movement resumed (not a new one from rest), after one pause
        assert {v["movement"] for v in resumed} == {v["movement"] for v in resumed[:1]}
        assert int(resumed[-1]["pauses"]) >= 1


def test_killing_the_controller_makes_the_sim_hold(tmp_path):
    with _killed_while_moving(tmp_path, "dmp_controller") as (system, killed):
        system.spin_until(lambda: _latest_status(system, "/iiwa_sim/status").get("mode") == "holding", 10.0)
        holding = _status_after(system, "/iiwa_sim/status", killed, lambda v: v["mode"] == "holding")
        assert holding is not None, "the simulator never held after the controller died"
        # the arm stays where it stopped
        late = [m.pose.pose.position for s, m in system.recorder.decoded("/ee_state") if s * 1e9 > killed + 0.7e9]
        assert len(late) > 50
        path = np.array([[p.x, p.y, p.z] for p in late])
        assert np.ptp(path, axis=0).max() < 0.002


@pytest.mark.parametrize("scenario", ["sphere_mid_motion", "box", "two_obstacles"])
def test_the_four_node_system_through_the_arm_bridge_gives_the_three_node_outcome(tmp_path, scenario):
    """controller -> arm_bridge -> iiwa_sim on joint commands (as a ros2_control arm): the outcome of
    the three-node system on the same scenario (and of the closed loop, its cores): same success, arm
    clearance within 1 cm. Every joint command is inside the URDF's limits, and the graph is the
    documented one."""
    from dmp_obstacle_avoidance.arm.kinematics import ArmModel
    from dmp_obstacle_avoidance.closed_loop.simulation import simulate_scene
    from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    result, graph, messages = _run(tmp_path, "learnt", scenario, bridge=True,
                                   topics=ANALYSED_TOPICS + ("/arm_bridge/status", "/joint_trajectory"))
    choice = build_coupling()
    closed = simulate_scene(load_scene(scenario_path(scenario)), choice.coupling, choice.dmp)
    bridge = {kv.key: kv.value for kv in messages["/arm_bridge/status"][-1][1].values}
    holds = sorted({kv.value for _, m in messages["/arm_bridge/status"] for kv in m.values if kv.key == "reason"})
    assert result.success and closed.success, (result.summary_row(), closed.min_clearance, bridge, holds,
                                               {k: result.loop.get(k) for k in ("mode", "reason", "pauses")})
    _assert_same_clearance(result, closed.min_clearance)
    three = _learnt(tmp_path) if scenario == "sphere_mid_motion" else _run(tmp_path, "learnt", scenario)[0]
    assert three.success == result.success and three.contacts == result.contacts == 0
    # against the three processes' clearance where their run is the cores' (the closed loop's, within 1 cm):
    # whether it is, is test_the_closed_loop_and_the_three_node_system_agree's to judge (on one core beside two
    # busy loops a three-node run kept 9.1 mm where the closed loop and the four nodes kept 26.9 mm)
    if not _paused(three) and abs(three.min_clearance - closed.min_clearance) < 0.01:
        _assert_same_clearance(result, three.min_clearance)
    commands = [m for _, m in messages["/joint_trajectory"]]
    assert len(commands) > 500
    arm = ArmModel()
    positions = np.array([m.points[0].positions for m in commands])
    velocities = np.array([m.points[0].velocities for m in commands])
    assert commands[0].joint_names == arm.joint_names
    assert np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))
    assert np.all(positions >= arm.lower) and np.all(positions <= arm.upper)
    assert np.all(np.abs(velocities) <= arm.velocity_limit)
    assert {m.points[0].time_from_start.nanosec for m in commands} == {4_000_000}  # one period at 250 Hz
    assert bridge["mode"] == "tracking" and bridge["refused"] == ""
    assert set(graph) == {"iiwa_sim", "arm_bridge", "dmp_controller", "obstacle_scenario"}
    _assert_graph(graph, {"iiwa_sim": {"command_interface": "joint"}})


@pytest.mark.parametrize("scenario", ["sphere_mid_motion", "moving_obstacle"])
def test_obstacles_seen_by_the_depth_camera_alone_are_avoided_as_the_markers_are(tmp_path, scenario):
    """The scenario's obstacles reach the controller only through iiwa_sim's depth camera (points,
    PointCloud2): the outcome of the marker run -- success, no contact -- and the arm's clearance
    within 2 cm of it (runs the busy machine did not pause). The controller saw the obstacle as
    one cluster (and no false one from the arm), and the graph is the documented one."""
    result, graph, messages = _run(tmp_path, "learnt", scenario, camera=True)
    markers = _learnt(tmp_path) if scenario == "sphere_mid_motion" else _run(tmp_path, "learnt", scenario)[0]
    assert markers.success and markers.contacts == 0, markers.summary_row()
    assert result.success and result.contacts == 0, (result.summary_row(), result.loop.get("cloud_counts"))
    if not (_paused(result) or _paused(markers)):
        assert abs(result.min_clearance - markers.min_clearance) < 0.02, (result.min_clearance, markers.min_clearance)
    clusters = {kv.value for _, m in messages["/status"] for kv in m.values if kv.key == "point_clusters"}
    assert clusters <= {"0", "1"} and "1" in clusters, clusters  # the sphere, and nothing from the arm
    assert int(result.loop["clouds"]) > 20
    # the one refusal: clouds without a joint state near their stamp (before the first joint states, or
    # with joint states late on a busy machine), whose arm cannot be told from obstacles
    refusals = [line for line in (tmp_path / "dmp_controller.log").read_text().splitlines()
                if "points refused" in line]
    assert all("points refused: no joint_states" in line for line in refusals), refusals
    _assert_graph(graph, {"iiwa_sim": {"camera": "true"},
                          "dmp_controller": {"use_points": "true", "use_markers": "false"},
                          "obstacle_scenario": {"sensor_only": "true"}})
