"""iiwa_sim as a separate process, driven over DDS."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ros_helpers import observer, ROOT, node_process, ros_env, spin_until, unique_domain

CONFIG = str(ROOT / "config" / "iiwa_sim.yaml")


@pytest.fixture
def ros(tmp_path):
    with observer("sim_test_observer") as (domain, node, executor):
        yield domain, node, executor, tmp_path


def test_streams_state_follows_setpoints_and_holds_when_client_dies(ros):
    domain, node, executor, tmp = ros
    odoms, joints, clearances = [], [], []
    node.create_subscription(Odometry, "ee_state", lambda m: odoms.append((time.monotonic(), m)), 50)
    node.create_subscription(JointState, "joint_states", lambda m: joints.append(m), 50)
    node.create_subscription(Float64, "clearance", lambda m: clearances.append(m.data), 50)
    with node_process(["iiwa_sim", "--ros-args", "--params-file", CONFIG], domain, tmp / "sim.log"):
        assert spin_until(executor, lambda: len(odoms) > 100, 30), (tmp / "sim.log").read_text()
        start = np.array([odoms[-1][1].pose.pose.position.x, odoms[-1][1].pose.pose.position.y,
                          odoms[-1][1].pose.pose.position.z])
        assert joints[-1].name[0] == "lbr_iiwa_joint_1" and len(joints[-1].position) == 7
        assert odoms[-1][1].header.frame_id == "world" and odoms[-1][1].child_frame_id == "lbr_iiwa_link_7"
        client = subprocess.Popen([sys.executable, str(ROOT / "test" / "setpoint_client.py"),
                                   *map(str, start), "0.15"], env=ros_env(domain),
                                  stdout=subprocess.PIPE, text=True, start_new_session=True)
        try:
            assert client.stdout.readline().strip() == "streaming"
            spin_until(executor, lambda: False, 1.5)
            moved = odoms[-1][1].pose.pose.position.y - start[1]
            # about 0.15 m/s for 1.5 s of wall time: a sanity bound (a busy machine steps the physics late)
            assert 0.01 < moved < 0.3
            # the simulated velocity reached the commanded 0.15 m/s (a busy machine may starve the
            # 500 Hz stream, so not at every instant: the command timeout brakes in between)
            speeds = [m.twist.twist.linear.y for t, m in odoms if t > odoms[-1][0] - 1.5]
            # and never ran away: below the controller's speed limit (1 m/s). Only the idle machine keeps it near
            # the command: this client's setpoints follow its wall clock, so a starved client's stream jumps
            # ahead after a gap (0.58 m/s measured with two busy loops on one core) and the arm catches up
            assert any(abs(s - 0.15) < 0.03 for s in speeds) and max(speeds) < 1.0, (max(speeds), speeds[::25])
        finally:
            os.killpg(client.pid, signal.SIGKILL)
            client.wait()
        killed = time.monotonic()
        spin_until(executor, lambda: False, 1.5)
        after = [(t - killed, m) for t, m in odoms if t > killed]
        # judged from 0.5 s of wall time on: a loaded machine steps the physics late (capped catch-up), and
        # the braking transient after the 0.05 s command timeout is simulated time
        late = [m for t, m in after if t > 0.5]
        ys = np.array([m.pose.pose.position.y for m in late])
        # command timeout 0.05 s: the arm stopped and holds still
        assert np.ptp(ys) < 0.001
        assert max(abs(m.twist.twist.linear.y) for m in late) < 0.01
        travelled = ys[0] - after[0][1].pose.pose.position.y
        assert travelled < 0.15 * 0.1 + 0.02  # at most the timeout's worth of motion plus braking
        # no obstacle was ever published: the clearance is "none near" (inf) throughout, never NaN or a number
        assert clearances and all(c == float("inf") for c in clearances)


def test_obstacle_marker_sets_clearance(ros):
    domain, node, executor, tmp = ros
    clearances, odoms = [], []
    node.create_subscription(Float64, "clearance", lambda m: clearances.append(m.data), 50)
    node.create_subscription(Odometry, "ee_state", lambda m: odoms.append(m), 10)
    pub = node.create_publisher(MarkerArray, "obstacles", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    with node_process(["iiwa_sim", "--ros-args", "--params-file", CONFIG], domain, tmp / "sim.log"):
        assert spin_until(executor, lambda: len(odoms) > 10 and pub.get_subscription_count() > 0, 30)
        assert clearances and clearances[-1] == float("inf")
        ee = odoms[-1].pose.pose.position
        marker = Marker()
        marker.header.frame_id = "world"
        marker.ns, marker.id, marker.type, marker.action = "test", 1, Marker.SPHERE, Marker.ADD
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = ee.x, ee.y + 0.3, ee.z
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = 0.1
        bad = Marker()
        bad.header.frame_id = "world"
        bad.ns, bad.id, bad.type, bad.action = "test", 2, Marker.SPHERE, Marker.ADD
        bad.scale.x = float("nan")
        pub.publish(MarkerArray(markers=[marker, bad]))
        assert spin_until(executor, lambda: clearances and np.isfinite(clearances[-1]), 5)
        assert 0.1 < clearances[-1] < 0.3
        delete = Marker()
        delete.action = Marker.DELETEALL
        pub.publish(MarkerArray(markers=[delete]))
        assert spin_until(executor, lambda: clearances[-1] == float("inf"), 5)
    log = (tmp / "sim.log").read_text()
    assert "obstacle refused" in log and "not finite" in log


def test_bad_parameters_exit_with_reason(tmp_path):
    result = subprocess.run([os.path.join(os.path.dirname(sys.executable), "iiwa_sim"),
                             "--ros-args", "-p", "kp:=-5.0"], env=ros_env(unique_domain()),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "configuration error" in result.stderr and "kp" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.skipif(os.geteuid() != 0, reason="a negative niceness needs root or CAP_SYS_NICE")
def test_nodes_request_the_configured_cpu_priority(ros, tmp_path):
    domain, node, executor, tmp = ros
    runs = (("iiwa_sim", CONFIG, []), ("iiwa_sim", CONFIG, ["-p", "camera:=true"]),
            ("dmp_controller", str(ROOT / "config" / "controller.yaml"), []))
    for exe, config, extra in runs:
        with node_process([exe, "--ros-args", "--params-file", config, *extra], domain,
                          tmp_path / f"{exe}.log") as proc:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and os.getpriority(os.PRIO_PROCESS, proc.pid) != -10:
                time.sleep(0.1)
            assert os.getpriority(os.PRIO_PROCESS, proc.pid) == -10, (tmp_path / f"{exe}.log").read_text()
            # every thread, the middleware's too (a niceness is per thread on Linux)
            threads = [int(tid) for tid in os.listdir(f"/proc/{proc.pid}/task")]
            assert len(threads) > 3 and all(os.getpriority(os.PRIO_PROCESS, tid) == -10 for tid in threads)
            # and the processes that work for it: the camera's renderer
            with open(f"/proc/{proc.pid}/task/{proc.pid}/children") as listing:
                children = [int(pid) for pid in listing.read().split()]
            assert len(children) == (1 if extra else 0)
            assert all(os.getpriority(os.PRIO_PROCESS, pid) == -10 for pid in children)
