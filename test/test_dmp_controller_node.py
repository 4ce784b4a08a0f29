"""dmp_controller as a separate process, driven over DDS by a test client."""
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.modes import Reason
from ros_helpers import ROOT, node_process, ros_env, spin_until, unique_domain

CONFIG = str(ROOT / "config" / "controller.yaml")
START = np.array([0.5, -0.3, 0.5])
GOAL = np.array([0.5, 0.3, 0.5])
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class Client:
    """The test's side: a static (or stopped) ee_state feed, setpoint and status recorders."""

    def __init__(self, domain):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("controller_test", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.setpoints, self.statuses = [], []
        self.node.create_subscription(MultiDOFJointTrajectory, "setpoint",
                                      lambda m: self.setpoints.append((time.monotonic(), m)), RELIABLE)
        self.node.create_subscription(DiagnosticStatus, "status", lambda m: self.statuses.append(m), 10)
        self.pub_ee = self.node.create_publisher(Odometry, "ee_state", 10)
        self.pub_goal = self.node.create_publisher(PoseStamped, "goal", RELIABLE)
        self.pub_obstacles = self.node.create_publisher(MarkerArray, "obstacles", RELIABLE)
        self.ee_position = START.copy()
        self.feeding = True
        self.ee_stamp_offset = 0.0
        self.node.create_timer(0.002, self._feed)

    def _feed(self):
        if not self.feeding:
            return
        msg = Odometry()
        msg.header.frame_id = "world"
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = map(float, self.ee_position)
        self.pub_ee.publish(msg)

    def spin(self, seconds):
        spin_until(self.executor, lambda: False, seconds)

    def wait(self, predicate, timeout=20.0):
        return spin_until(self.executor, predicate, timeout)

    def goal(self, goal, frame="world"):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, goal)
        self.pub_goal.publish(msg)

    def status_value(self, key, status=None):
        status = status or self.statuses[-1]
        return {kv.key: kv.value for kv in status.values}[key]

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def client():
    domain = unique_domain()
    c = Client(domain)
    c.domain = domain
    yield c
    c.close()


def position(msg):
    t = msg.points[0].transforms[0].translation
    return np.array([t.x, t.y, t.z])


def stamp_seconds(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def velocity(msg):
    v = msg.points[0].velocities[0].linear
    return np.array([v.x, v.y, v.z])


def acceleration(msg):
    a = msg.points[0].accelerations[0].linear
    return np.array([a.x, a.y, a.z])


def sphere_marker(centre, radius, mid=0, ns="scene", action=Marker.ADD):
    m = Marker()
    m.header.frame_id = "world"
    m.ns, m.id, m.type, m.action = ns, mid, Marker.SPHERE, action
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, centre)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 2 * radius
    return m


def node_ticks(client) -> int:
    """The node's own tick count, from its latest status (not what this client received)."""
    return int(client.status_value("ticks"))


@pytest.mark.parametrize("rate", [500.0, 1000.0])
def test_ticks_at_the_configured_rate_and_publishes_every_tick(client, tmp_path, rate):
    args = ["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", f"rate_hz:={rate}"]
    with node_process(args, client.domain, tmp_path / "ctrl.log"):
        assert client.wait(lambda: len(client.setpoints) > 50 and client.statuses), (tmp_path / "ctrl.log").read_text()
        before, started = node_ticks(client), time.monotonic()
        client.setpoints.clear()
        client.spin(5.0)
        ticks, elapsed = node_ticks(client) - before, time.monotonic() - started
        # a sanity bound on the node's own count (the rate itself is a bench figure: bench_controller.py,
        # bench_loop.py); a busy machine gives the node less (a fifth with two busy loops on one core),
        # never a tenth
        assert ticks >= 0.1 * rate * elapsed, f"{ticks} ticks in {elapsed:.1f} s at {rate} Hz"
        assert client.setpoints, "no setpoint received"
        assert float(client.status_value("rate_hz")) == rate
        assert client.status_value("backend") == "compiled"


def test_follows_dmp_reacts_to_obstacle_and_delete_restores(client, tmp_path):
    with node_process(["dmp_controller", "--ros-args", "--params-file", CONFIG], client.domain, tmp_path / "c.log"):
        assert client.wait(lambda: len(client.setpoints) > 20 and client.pub_goal.get_subscription_count() > 0)
        # before any goal: holding the measured position
        assert np.allclose(position(client.setpoints[-1][1]), START, atol=1e-9)
        client.goal(GOAL)
        assert client.wait(lambda: position(client.setpoints[-1][1])[1] > START[1] + 0.1)
        points = np.array([position(m) for _, m in client.setpoints])
        # along the straight reach towards the goal: y monotonic (the min-jerk primitive starts with a
        # 4 um backward transient, its forcing-term fit being 1.2 % off at phase 1; late ticks integrate
        # longer steps), x and z on the line
        assert np.all(np.diff(points[:, 1]) >= -1e-4), np.diff(points[:, 1]).min()
        assert np.abs(points[:, [0, 2]] - START[[0, 2]]).max() < 1e-3
        # an obstacle just ahead: the command changes (how soon is a bench figure: bench_loop.py)
        ahead = position(client.setpoints[-1][1]) + np.array([0.0, 0.06, 0.01])
        n_before = len(client.setpoints)
        client.pub_obstacles.publish(MarkerArray(markers=[sphere_marker(ahead, 0.03)]))
        first = {}  # the first status with the coupling on: a busy machine may read later ones past the sphere

        def coupling_on():
            norm = float(client.status_value("coupling_norm"))
            if norm > 0 and not first:
                first["coupling"] = np.array([float(v) for v in client.status_value("coupling").split(",")])
                first["norm"] = norm
            return norm > 0
        assert client.wait(coupling_on, 5.0)
        client.spin(0.05)
        accel = np.array([acceleration(m) for _, m in client.setpoints[n_before - 3:]])
        jumps = np.linalg.norm(np.diff(accel, axis=0), axis=1)
        assert jumps[2:].max() > max(20 * jumps[:2].max(), 0.5), jumps
        assert client.status_value("active_obstacles") == "1"
        # C_t steers the hand across its path (orthogonal to the motion along y), and not under the
        # sphere, whose centre is 1 cm above the path: the default model's demonstrators pass an
        # obstacle over it or around it, never under (learning/workspace_demos.py); here it goes round
        coupling = first["coupling"]
        size = np.linalg.norm(coupling)
        assert abs(coupling[1]) < 0.1 * size and coupling[2] > -0.2 * size, coupling
        assert size == pytest.approx(first["norm"], rel=1e-4)
        client.pub_obstacles.publish(MarkerArray(markers=[sphere_marker(ahead, 0.03, action=Marker.DELETE)]))
        assert client.wait(lambda: client.status_value("active_obstacles") == "0"
                           and float(client.status_value("coupling_norm")) == 0.0, 2.0)
        # and it still arrives at the goal, then holds
        assert client.wait(lambda: np.linalg.norm(position(client.setpoints[-1][1]) - GOAL) < 0.003, 10.0)
        assert client.wait(lambda: client.status_value("mode") == "holding", 5.0)


def test_fuzzed_inputs_never_crash_or_break_limits(client, tmp_path):
    with node_process(["dmp_controller", "--ros-args", "--params-file", CONFIG], client.domain,
                      tmp_path / "c.log") as proc:
        assert client.wait(lambda: len(client.setpoints) > 20 and client.pub_obstacles.get_subscription_count() > 0)
        client.goal(GOAL)
        rng = np.random.default_rng(5)
        nasty = [float("nan"), float("inf"), -float("inf"), 0.0, -1.0, 1e300]
        for round_ in range(20):
            markers = []
            for i in range(10):
                m = sphere_marker(rng.normal(0.5, 0.2, 3), abs(rng.normal(0.05, 0.02)), mid=i)
                m.type = int(rng.choice([Marker.SPHERE, Marker.CUBE, Marker.CYLINDER, Marker.ARROW, 99]))
                if rng.random() < 0.5:
                    setattr(m.pose.position, "xyz"[rng.integers(3)], float(rng.choice(nasty)))
                if rng.random() < 0.3:
                    m.scale.y = float(rng.choice(nasty))
                if rng.random() < 0.2:
                    m.pose.orientation.x, m.pose.orientation.w = 3.0, 3.0
                if rng.random() < 0.2:
                    m.header.frame_id = "base_link"
                markers.append(m)
            client.pub_obstacles.publish(MarkerArray(markers=markers))
            client.pub_obstacles.publish(MarkerArray())  # empty
            client.goal([float("nan"), 0.0, 0.5])
            client.goal([5.0, 5.0, 5.0])
            client.goal(GOAL, frame="map")
            client.ee_position = START + rng.normal(0, 0.01, 3)
            if round_ % 5 == 0:
                client.ee_position = np.array([float("nan"), 0.0, 0.0])
            client.spin(0.05)
            client.ee_position = START.copy()
        crowd = [sphere_marker([0.2 + 0.003 * i, 0.5, 0.9], 0.01, mid=1000 + i) for i in range(200)]
        client.pub_obstacles.publish(MarkerArray(markers=crowd))
        # out-of-order stamps: an ee_state from the past
        old = Odometry()
        old.header.frame_id = "world"
        old.pose.pose.position.x = 0.1
        client.pub_ee.publish(old)
        ticks = node_ticks(client)
        client.spin(1.5)
        # it kept ticking through the flood: the node's own count, from its status, grows by 100 (waited
        # for, not timed: on a starved core the status this client has received lags the node)
        client.wait(lambda: node_ticks(client) - ticks > 100)
        assert proc.poll() is None, "controller died"
        assert client.setpoints, "no setpoint received"
        assert node_ticks(client) - ticks > 100, (ticks, node_ticks(client))
        shipped = ControllerConfig()
        peak = 0.0
        for _, m in client.setpoints:
            p, v, a = position(m), velocity(m), acceleration(m)
            assert np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))
            assert np.linalg.norm(v) <= shipped.max_velocity + 1e-9
            assert np.all(p >= [-0.9, -0.9, 0.05]) and np.all(p <= [0.9, 0.9, 1.2])
            peak = max(peak, float(np.linalg.norm(a)))
        # past max_acceleration only while a stiff barrier bound is in force (an obstacle appearing close
        # to the moving point: a starved core lets the point move further between the fuzzed markers),
        # and never past the emergency's limit
        assert peak <= max(shipped.max_acceleration, shipped.barrier_emergency_acceleration) + 1e-9, peak
        if peak > shipped.max_acceleration + 1e-9:
            assert "barrier_emergency=" in client.status_value("limits_hit"), (peak, client.status_value("limits_hit"))
        assert int(client.status_value("active_obstacles")) >= 200
    log = (tmp_path / "c.log").read_text()
    assert "refused" in log and "Traceback" not in log


def call(client, srv_type, name, request, timeout=10.0):
    cli = client.node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), name
    future = cli.call_async(request)
    assert client.wait(future.done, timeout)
    return future.result()


def test_parameters_services_and_stale_state(client, tmp_path):
    args = ["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", "movement_duration:=1.5"]
    with node_process(args, client.domain, tmp_path / "c.log"):
        assert client.wait(lambda: len(client.setpoints) > 20)
        got = call(client, GetParameters, "/dmp_controller/get_parameters",
                   GetParameters.Request(names=["movement_duration", "max_acceleration", "gamma"]))
        assert got.values[0].double_value == 1.5
        assert got.values[1].double_value == 7.5
        assert list(got.values[2].double_array_value) == [4000.0, 4000.0, 40.0]
        bad = call(client, SetParameters, "/dmp_controller/set_parameters",
                   SetParameters.Request(parameters=[Parameter("max_velocity", value=-2.0).to_parameter_msg()]))
        assert not bad.results[0].successful and "max_velocity" in bad.results[0].reason
        bad = call(client, SetParameters, "/dmp_controller/set_parameters",
                   SetParameters.Request(parameters=[Parameter("workspace_min", value=[1.0, 1.0, 1.0]).to_parameter_msg()]))
        assert not bad.results[0].successful and "workspace" in bad.results[0].reason
        ok = call(client, SetParameters, "/dmp_controller/set_parameters",
                  SetParameters.Request(parameters=[Parameter("max_velocity", value=0.2).to_parameter_msg()]))
        assert ok.results[0].successful
        before = len(client.setpoints)
        started = call(client, Trigger, "/dmp_controller/start", Trigger.Request())
        assert started.success

        def speeds():
            return [np.linalg.norm(velocity(m)) for _, m in client.setpoints[before:]]
        # waited for, not timed: on a starved host the setpoints this client receives lag the node
        assert client.wait(lambda: max(speeds(), default=0.0) > 0.19, 10.0), max(speeds(), default=0.0)
        client.spin(0.3)
        assert max(speeds()) <= 0.2 + 1e-9  # the new limit acted on the next ticks, and holds
        # the ee_state publisher stops: the setpoint brakes to rest and holds, and says so. Judged on
        # the setpoints the node stamped after the feed stopped (its clock is this machine's): on a
        # starved host this client's feed can stall before, pausing and resuming the movement, and
        # that pause's setpoints at rest may still be queued here.
        client.feeding = False
        stopped = time.time()

        def since_stop():
            return [(stamp_seconds(m), float(np.linalg.norm(velocity(m)))) for _, m in client.setpoints
                    if stamp_seconds(m) > stopped]
        assert client.wait(lambda: any(speed == 0.0 for _, speed in since_stop()), 5.0)
        rest = next(t for t, speed in since_stop() if speed == 0.0)

        def held():
            return [(round(t - stopped, 4), speed) for t, speed in since_stop() if t >= rest]
        # more than 50 setpoints from rest on, waited for: with two busy loops 0.3 s of spinning
        # brought this client 33 of them
        assert client.wait(lambda: len(held()) > 50, 5.0), len(held())
        assert all(speed == 0.0 for _, speed in held()), [x for x in held() if x[1]][:10]
        assert client.status_value("stale_ee_state") == "true"
        assert client.statuses[-1].level == DiagnosticStatus.WARN
        # the feed returns: the movement resumes towards the default goal
        client.feeding = True
        assert client.wait(lambda: np.linalg.norm(velocity(client.setpoints[-1][1])) > 0.05, 3.0)
        assert call(client, Trigger, "/dmp_controller/stop", Trigger.Request()).success
        assert client.wait(lambda: client.status_value("mode") == "holding", 3.0)
        assert call(client, Trigger, "/dmp_controller/reset", Trigger.Request()).success


def test_bad_configuration_exits_with_reason(tmp_path):
    import subprocess
    import sys
    import os
    exe = os.path.join(os.path.dirname(sys.executable), "dmp_controller")
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("dmp_controller:\n  ros__parameters:\n    rate_hz: [1, 2\n")
    cases = [(["--ros-args", "--params-file", str(bad_yaml)], "params file"),
             (["--ros-args", "-p", "rate_hz:=5000.0"], "rate_hz"),
             (["--ros-args", "-p", "rate_hz:=500"], "rate_hz"),  # an integer for a double
             (["--ros-args", "-p", "executor:=threads"], "executor"),
             (["--ros-args", "-p", "model_file:=/nonexistent.npz"], "no such model file"),
             (["--ros-args", "-p", "end_effector_frame:=nowhere"], "no frame 'nowhere'"),
             (["--ros-args", "-p", "robot_description:=<robot name='x'><link"], "robot_description")]
    from concurrent.futures import ThreadPoolExecutor

    def start(args):  # each on a domain of its own, exiting on its error: two at a time, one per core
        return subprocess.run([exe, *args], env=ros_env(unique_domain()), capture_output=True, text=True, timeout=60)
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(start, [args for args, _ in cases]))
    for (args, reason), result in zip(cases, results):
        assert result.returncode == 2, (args, result.stderr)
        assert "configuration error" in result.stderr and reason in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_an_absurd_marker_is_refused_and_a_crowd_neither_slows_the_loop_nor_is_ignored(client, tmp_path):
    """A sphere on the path and a goal; then a sphere of 1e9 m and 200 small spheres half a metre
    from the path; then a goal back to the start. The giant is refused by name, and the node keeps
    ticking through the movement (its own count) to the start. A goal towards the crowd then brings
    more of it within reach than obstacle_budget: the movement brakes and says so, the node keeps
    ticking, and once the crowd is deleted the same movement resumes and arrives. Every setpoint is
    finite."""
    args = ["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", "rate_hz:=500.0"]
    with node_process(args, client.domain, tmp_path / "c.log") as proc:
        assert client.wait(lambda: len(client.setpoints) > 20 and client.pub_obstacles.get_subscription_count() > 0)
        client.pub_obstacles.publish(MarkerArray(markers=[sphere_marker([0.5, 0.0, 0.52], 0.04)]))
        client.goal(GOAL)
        assert client.wait(lambda: client.status_value("active_obstacles") == "1"
                           and client.status_value("mode") == "moving", 10.0)
        giant = sphere_marker([0.4, 0.0, 0.4], 0.5e9, mid=1)
        crowd = [sphere_marker([0.3 + 0.001 * i, 0.5, 0.9], 0.01, ns="crowd", mid=i) for i in range(200)]
        client.pub_obstacles.publish(MarkerArray(markers=[giant]))
        client.pub_obstacles.publish(MarkerArray(markers=crowd))
        assert client.wait(lambda: client.status_value("active_obstacles") == "201", 10.0)
        client.goal(START)
        assert client.wait(lambda: client.status_value("movement") == "2", 10.0)
        assert client.wait(lambda: client.status_value("reason") == "goal reached", 30.0), client.status_value("reason")
        # the node's own rate over that movement: a sanity bound here (the tick's cost with a crowd is a bench
        # row, bench_controller.py controller_tick_crowd; two busy loops on one core leave the node about half)
        assert float(client.status_value("movement_rate_hz")) >= 0.25 * 500.0, client.status_value("movement_rate_hz")
        assert np.linalg.norm(position(client.setpoints[-1][1]) - START) < 0.01

        client.goal(GOAL)  # its end is within reach of 50 of the crowd
        assert client.wait(lambda: client.status_value("reason") == Reason.OBSTACLE_BUDGET, 10.0), \
            client.status_value("reason")
        assert int(client.status_value("obstacles_over_budget")) > 0
        assert int(client.status_value("considered_obstacles")) == 16  # the shipped budget
        ticks = node_ticks(client)
        client.setpoints.clear()
        client.spin(1.0)
        # braking, it keeps ticking: its own count grows by 125 (waited for: on a starved core the status
        # this client has received lags the node)
        client.wait(lambda: node_ticks(client) - ticks >= 0.25 * 500.0, 10.0)
        assert node_ticks(client) - ticks >= 0.25 * 500.0, (ticks, node_ticks(client))
        braking = list(client.setpoints)
        assert braking and np.linalg.norm(velocity(braking[-1][1])) == 0.0  # braked to rest
        delete = Marker(ns="crowd", action=Marker.DELETEALL)
        delete.header.frame_id = "world"
        client.pub_obstacles.publish(MarkerArray(markers=[delete]))
        assert client.wait(lambda: client.status_value("reason") == "goal reached", 30.0), client.status_value("reason")
        assert client.status_value("movement") == "3"  # the same movement, resumed
        for _, m in braking + client.setpoints:
            assert np.all(np.isfinite(position(m))) and np.all(np.isfinite(velocity(m)))
            assert np.all(np.isfinite(acceleration(m)))
        assert np.linalg.norm(position(client.setpoints[-1][1]) - GOAL) < 0.01
        assert proc.poll() is None
    log = (tmp_path / "c.log").read_text()
    assert "scene/1" in log and "max_obstacle_size" in log and "Traceback" not in log


def test_joint_states_measure_the_arm_and_malformed_ones_are_refused(client, tmp_path):
    """The node measures the arm from ``joint_states`` (sensor-data QoS): status says so. Wrong
    names, missing joints, NaN and out-of-order stamps are refused with a throttled message,
    the setpoints stay finite, and joint states that stop mid-movement pause it."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    pub = client.node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    feed = {"good": True, "bad": None}

    def publish():
        msg = JointState()
        msg.header.stamp = client.node.get_clock().now().to_msg()
        if feed["bad"] == "old":  # a stamp from long ago: out of order
            msg.name, msg.position, msg.header.stamp.sec = names, list(DEFAULT_Q), 1
            pub.publish(msg)
        elif feed["bad"] is not None:
            msg.name, msg.position = feed["bad"]
            pub.publish(msg)
        elif feed["good"]:
            msg.name, msg.position = names, list(DEFAULT_Q)
            pub.publish(msg)
    client.node.create_timer(0.01, publish)
    with node_process(["dmp_controller", "--ros-args", "--params-file", CONFIG], client.domain,
                      tmp_path / "c.log") as proc:
        assert client.wait(lambda: len(client.setpoints) > 20 and pub.get_subscription_count() > 0)
        assert client.wait(lambda: client.statuses and client.status_value("arm") == "measured", 10.0)
        log_file = tmp_path / "c.log"
        for bad, said in (((names[:-1], list(DEFAULT_Q)[:-1]), "missing"), ((["x"] * 7, list(DEFAULT_Q)), "named twice"),
                          ((names, [float("nan")] * 7), "not finite"), ("old", "out of order")):
            feed["bad"] = bad
            # the node logs a refusal at most once a second: each kind until its message is logged (a
            # fixed second and a bit missed one when two busy loops delayed the messages)
            assert client.wait(lambda: said in log_file.read_text(), 10.0), said
        feed["bad"] = None
        client.spin(0.3)
        assert client.status_value("arm") == "measured"
        refused = client.status_value("refused")
        assert "joint_states" in refused, refused
        client.goal(GOAL)
        assert client.wait(lambda: client.status_value("mode") == "moving", 5.0)
        feed["good"] = False  # the arm's joint states stop mid-movement
        assert client.wait(lambda: client.status_value("reason") == Reason.JOINT_STATES_STALE, 5.0)
        assert client.status_value("mode") == "paused" and client.statuses[-1].level == DiagnosticStatus.WARN
        feed["good"] = True
        assert client.wait(lambda: client.status_value("mode") in ("moving", "holding"), 5.0)
        assert proc.poll() is None
        for _, m in client.setpoints:
            assert np.all(np.isfinite(position(m))) and np.all(np.isfinite(acceleration(m)))
    log = (tmp_path / "c.log").read_text()
    assert "joint_states" in log and "missing" in log and "not finite" in log and "out of order" in log
    assert "Traceback" not in log


def test_setpoint_pose_and_twist_are_the_same_ticks_setpoint_decimated(client, tmp_path):
    """For Cartesian stacks: setpoint_pose (PoseStamped) and setpoint_twist (TwistStamped) are the
    MultiDOFJointTrajectory setpoint of the same tick (the same stamp), every n-th of them."""
    from geometry_msgs.msg import TwistStamped
    poses, twists = [], []
    client.node.create_subscription(PoseStamped, "setpoint_pose", poses.append, RELIABLE)
    client.node.create_subscription(TwistStamped, "setpoint_twist", twists.append, RELIABLE)
    args = ["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", "cartesian_output_rate_hz:=200.0"]
    with node_process(args, client.domain, tmp_path / "c.log"):
        assert client.wait(lambda: len(client.setpoints) > 20 and client.pub_goal.get_subscription_count() > 0)
        client.goal(GOAL)
        assert client.wait(lambda: position(client.setpoints[-1][1])[1] > START[1] + 0.2)
        client.spin(0.2)
    stamp = lambda header: (header.stamp.sec, header.stamp.nanosec)
    by_stamp = {stamp(m.header): m for _, m in client.setpoints}
    matched = [(p, by_stamp[stamp(p.header)]) for p in poses if stamp(p.header) in by_stamp]
    assert len(matched) > 50  # a busy machine's subscriber misses some of the 1 kHz setpoints: those are not judged
    moving = 0
    for pose, sp in matched:
        tf = sp.points[0].transforms[0]
        assert pose.header.frame_id == sp.header.frame_id == "world"
        assert [pose.pose.position.x, pose.pose.position.y, pose.pose.position.z] == \
            [tf.translation.x, tf.translation.y, tf.translation.z]
        o = pose.pose.orientation
        assert [o.x, o.y, o.z, o.w] == [tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w] == [0, 1, 0, 0]
        moving += abs(velocity(sp)[1]) > 0.01
    assert moving > 10
    twist_stamps = {stamp(t.header): t for t in twists}
    for pose, sp in matched:
        t = twist_stamps.get(stamp(pose.header))
        if t is not None:
            assert [t.twist.linear.x, t.twist.linear.y, t.twist.linear.z] == list(velocity(sp))
    assert len(set(twist_stamps) & {stamp(p.header) for p in poses}) > 50
    # decimated: 1 kHz setpoints, 200 Hz Cartesian outputs (every 5th setpoint)
    ratio = len([s for s in client.setpoints]) / max(len(poses), 1)
    assert 3.0 < ratio < 8.0, ratio


def test_point_clouds_become_obstacles_and_bad_clouds_are_refused(client, tmp_path):
    """With use_points the node takes points (PointCloud2, sensor-data QoS): a sphere's cloud is
    one cluster, and the arm's own cloud, rendered by the simulator's camera at the posture the
    joint states give, none. An empty cloud, a cloud of NaNs, one in an unknown frame, one
    without a z field, one with too few bytes and one with 10x a camera's points get a throttled
    message or the empty result; the node lives on and every setpoint is finite."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState, PointCloud2
    from dmp_obstacle_avoidance.ros.point_clouds import xyz_cloud
    from dmp_obstacle_avoidance.sim.depth_camera import DepthCamera
    from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig
    sim = ArmSimulator(SimConfig())
    camera = DepthCamera(sim.world.client)
    q, _ = sim.world.joint_state()

    def returns():  # the pixels with a return, as iiwa_sim publishes them
        points = camera.points().reshape(-1, 3)
        return points[np.isfinite(points).all(axis=1)]
    arm_alone = returns()
    sim.set_obstacles({"s": __import__("dmp_obstacle_avoidance.geometry.shapes", fromlist=["Sphere"]).Sphere(
        [0.5, -0.3, 0.4], 0.05)})
    with_sphere = returns()
    sim.close()
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    pub_joints = client.node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    pub_points = client.node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    shown = []  # the clusters ~/markers shows
    client.node.create_subscription(MarkerArray, "/dmp_controller/markers", lambda m: shown.extend(
        k for k in m.markers if k.ns == "point_clusters" and k.action == Marker.ADD), 10)

    def joints():
        msg = JointState(name=names, position=[float(v) for v in q])
        msg.header.stamp = client.node.get_clock().now().to_msg()
        pub_joints.publish(msg)
    client.node.create_timer(0.01, joints)

    def cloud(points, frame="camera_depth_optical_frame"):
        msg = xyz_cloud(points, frame, client.node.get_clock().now().to_msg())
        pub_points.publish(msg)
        return msg

    def clusters():
        return int(client.status_value("point_clusters"))
    with node_process(["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", "use_points:=true",
                       "-p", "points_timeout:=0.3"], client.domain, tmp_path / "c.log") as proc:
        assert client.wait(lambda: len(client.setpoints) > 20 and pub_points.get_subscription_count() > 0)
        assert client.wait(lambda: client.statuses and client.status_value("arm") == "measured", 10.0)
        for _ in range(5):
            cloud(with_sphere)
            client.spin(0.07)
        assert client.wait(lambda: clusters() == 1, 5.0), client.status_value("cloud_counts")
        assert client.wait(lambda: shown, 2.0)
        assert shown[-1].type == Marker.SPHERE and abs(shown[-1].pose.position.y + 0.3) < 0.01
        assert client.wait(lambda: clusters() == 0, 5.0)  # no longer seen: gone after points_timeout
        for _ in range(5):
            cloud(arm_alone)
            client.spin(0.07)
        client.spin(0.3)
        counts = client.status_value("cloud_counts")
        assert clusters() == 0 and int(dict(kv.split("=") for kv in counts.split(","))["voxels"]) > 300, counts
        no_z, short, old = cloud(with_sphere), cloud(with_sphere), cloud(with_sphere)
        no_z.fields = no_z.fields[:2]
        short.data = short.data[:100]
        old.header.stamp.sec -= 100
        # more points than points_max: 10x a camera's cloud is over it (192,000 points; the core test sends
        # those), but 2.3 MB do not cross a default socket buffer (212 kB) best effort: points_max comes down
        result = call(client, SetParameters, "/dmp_controller/set_parameters", SetParameters.Request(
            parameters=[Parameter("points_max", value=len(with_sphere) // 10).to_parameter_msg()]))
        assert result.results[0].successful, result.results[0].reason
        for send in (lambda: cloud(np.zeros((0, 3))), lambda: cloud(np.full((40, 30, 3), np.nan)),
                     lambda: cloud(with_sphere),
                     lambda: cloud(with_sphere, frame="some_camera"),
                     lambda: pub_points.publish(no_z), lambda: pub_points.publish(short),
                     lambda: pub_points.publish(old)):
            for _ in range(5):  # best effort: a cloud may be lost; the node logs a refusal once a second
                send()
                client.spin(0.3)
        assert proc.poll() is None
        assert "points" in client.status_value("refused")
        for _, m in client.setpoints:
            assert np.all(np.isfinite(position(m))) and np.all(np.isfinite(acceleration(m)))
    log = (tmp_path / "c.log").read_text()
    assert "points_max" in log and "some_camera" in log and "no field z" in log and "bytes" in log, log[-3000:]
    assert "out of order" in log
    assert "Traceback" not in log


def test_a_refused_model_file_falls_back_to_hand_tuned_and_says_so(tmp_path):
    """The shipped (neural) model file where model_family asks for a linear one, and a model file
    with a layer's weights removed: each node starts with the hand-tuned term, logs why, says so
    in status (coupling_source) and still follows a goal with finite setpoints. Each case has its
    own domain and client, so nothing the first node sent late can be read as the second's."""
    from dmp_obstacle_avoidance.coupling.model_files import default_model_path
    with np.load(default_model_path(), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "network.layer1.weights"}
    stripped = tmp_path / "no_weights.npz"
    np.savez(stripped, **arrays)
    cases = [(["-p", f"model_file:={default_model_path()}", "-p", "model_family:=linear"],
              "a neural model file, and a linear model was asked for"),
             (["-p", f"model_file:={stripped}"], "layer1.weights")]
    for i, (extra, reason) in enumerate(cases):
        domain = unique_domain()
        client = Client(domain)
        args = ["dmp_controller", "--ros-args", "--params-file", CONFIG, "-p", "rate_hz:=250.0", *extra]
        log = tmp_path / f"c{i}.log"
        try:
            with node_process(args, domain, log):
                assert client.wait(lambda: client.statuses and client.pub_goal.get_subscription_count() > 0, 60.0)
                source = client.status_value("coupling_source")
                assert source.startswith("hand-tuned") and "model refused" in source and reason in source, source
                goal = PoseStamped()
                goal.header.frame_id = "world"
                goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = map(float, GOAL)
                count = len(client.setpoints)
                client.pub_goal.publish(goal)
                assert client.wait(lambda: len(client.setpoints) > count + 50, 20.0)
                positions = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y,
                                       p.transforms[0].translation.z]
                                      for _, m in client.setpoints[count:] for p in m.points])
                assert np.all(np.isfinite(positions)) and np.linalg.norm(positions[-1] - START) > 1e-4
        finally:
            client.close()
        assert "model refused" in log.read_text() and reason in log.read_text()
