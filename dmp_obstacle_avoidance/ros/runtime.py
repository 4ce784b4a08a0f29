"""Running a node: executor choice, gc.freeze, clean exit on Ctrl-C / SIGTERM,
configuration errors as a one-line reason and exit code 2."""
from __future__ import annotations

import gc
import os
import sys

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from dmp_obstacle_avoidance.ros.params import ConfigError


class Publications:
    """A node's publishes, none of which may end it: a publish that Fast DDS cannot complete
    within the writers' ``max_blocking_time`` (``config/fastdds_profile.xml``: 2 ms) raises
    ``RCLError``; it is counted, reported (throttled), and the node's loop goes on with the
    next one."""

    def __init__(self, node):
        self.node = node
        self.failed = 0

    def publish(self, publisher, msg) -> bool:
        try:
            publisher.publish(msg)
            return True
        except RCLError as exc:
            self.failed += 1
            self.node.get_logger().warning(f"{publisher.topic_name}: not published ({str(exc).strip()}); "
                                           f"{self.failed} so far", throttle_duration_sec=1.0)
            return False


def _request_priority(node):
    """Apply the node's ``cpu_nice`` parameter, if it has one (refused: a warning).

    On Linux a niceness belongs to a thread: the middleware's threads (Fast DDS
    receive and event threads) exist already when the node is built, so each of
    the process's threads gets it; threads started later inherit it. The node's
    helper processes (``helper_pids()``, e.g. iiwa_sim's camera renderer, started
    while the node was built) get it too."""
    if not node.has_parameter("cpu_nice"):
        return
    nice = int(node.get_parameter("cpu_nice").value)
    try:
        threads = [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    helpers = list(node.helper_pids()) if hasattr(node, "helper_pids") else []
    try:
        for tid in helpers + threads:  # the helpers first: the main thread at cpu_nice means all are
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError as exc:
        node.get_logger().warn(f"cpu_nice {nice} refused ({exc.strerror}): running at niceness "
                               f"{os.getpriority(os.PRIO_PROCESS, 0)}")


def run_node(factory, name: str, args=None, executor_kind: str = "single") -> int:
    """Create the node with ``factory()`` and spin it until shutdown."""
    try:
        rclpy.init(args=args)
    except Exception as exc:  # e.g. a malformed --params-file: rcl refuses it here
        print(f"{name}: configuration error: {exc}".strip(), file=sys.stderr)
        return 2
    node = None
    try:
        node = factory()
        _request_priority(node)
        kind = getattr(node, "executor_kind", executor_kind)
        if kind == "events":
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        gc.freeze()  # DESIGN.md section 6: removes the 7-8 ms collector stalls at 1 kHz
        if kind == "events":
            # EventsExecutor.spin() hangs after the first timer event in these wheels
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            executor.spin()
    except (ConfigError, ValueError) as exc:  # ValueError: a model file or config the core refused
        print(f"{name}: configuration error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # a callback that ran while SIGTERM shut the context down: a normal stop
    finally:
        if node is not None:
            closer = getattr(node, "close", None)
            if closer is not None:
                closer()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
