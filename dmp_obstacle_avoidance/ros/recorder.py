"""Records ROS topics as raw CDR in a context of its own (no deserialisation on the
hot path: a 1 kHz recorder competes with the nodes for two cores); decodes on
demand and writes a rosbag2 (rosbags, MCAP). ``tools.system_run`` uses it."""
from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Dict, List

#: Recorded topics: name -> (message type as "pkg/msg/Name", QoS kind).
TOPICS = {
    "/ee_state": ("nav_msgs/msg/Odometry", "best_effort"),
    "/setpoint": ("trajectory_msgs/msg/MultiDOFJointTrajectory", "reliable"),
    "/joint_states": ("sensor_msgs/msg/JointState", "best_effort"),
    "/status": ("diagnostic_msgs/msg/DiagnosticStatus", "reliable"),
    "/clearance": ("std_msgs/msg/Float64", "reliable"),
    "/contacts": ("std_msgs/msg/Int32", "reliable"),
    "/obstacles": ("visualization_msgs/msg/MarkerArray", "latched"),
    "/world_obstacles": ("visualization_msgs/msg/MarkerArray", "latched"),
    "/goal": ("geometry_msgs/msg/PoseStamped", "latched"),
    "/obstacle_scenario/scenario_time": ("std_msgs/msg/Float64", "reliable"),
    "/iiwa_sim/status": ("diagnostic_msgs/msg/DiagnosticStatus", "reliable"),
    "/arm_bridge/status": ("diagnostic_msgs/msg/DiagnosticStatus", "reliable"),
    "/joint_trajectory": ("trajectory_msgs/msg/JointTrajectory", "reliable"),
}

def _message_class(type_name: str):
    import importlib
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _qos(kind: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if kind == "best_effort":
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    durability = DurabilityPolicy.TRANSIENT_LOCAL if kind == "latched" else DurabilityPolicy.VOLATILE
    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      durability=durability)


class Recorder:
    """Raw subscriptions on every recorded topic, in a context of its own."""

    def __init__(self, domain: int, topics: Dict[str, tuple] = TOPICS):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        self.context = rclpy.Context()
        # rclpy's own SIGINT handler would swallow Ctrl-C here: keep Python's, so the supervisor stops the nodes
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("demo_recorder", context=self.context)
        # the events executor costs far less per message than rebuilding a wait set per spin_once
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.topics = dict(topics)
        self.messages: Dict[str, List[tuple]] = {name: [] for name in topics}
        # Ctrl-C sets a flag that spin() turns into KeyboardInterrupt: raised inside a subscription
        # callback that the executor's C++ runs, the exception would be swallowed and the run go on
        self.interrupted = False
        self._spinning = False
        self._previous_sigint = None
        try:
            self._previous_sigint = signal.signal(signal.SIGINT, self._on_sigint)
        except ValueError:  # not the main thread
            pass
        self._wall_offset = time.time_ns() - time.monotonic_ns()
        for name, (type_name, kind) in topics.items():
            store = self.messages[name]
            self.node.create_subscription(_message_class(type_name), name,
                                          lambda data, store=store: store.append((time.monotonic_ns(), data)),
                                          _qos(kind), raw=True)

    def spin(self, seconds: float = 0.0):
        end = time.monotonic() + seconds
        while True:
            self._spinning = True
            try:
                self.executor.spin_once(timeout_sec=0.005)
            finally:
                self._spinning = False
            if self.interrupted:
                raise KeyboardInterrupt
            if time.monotonic() >= end:
                break

    def _on_sigint(self, signum, frame):
        self.interrupted = True
        if not self._spinning:  # plain Python code: the usual KeyboardInterrupt, right here
            raise KeyboardInterrupt

    def since(self, topic: str, t_ns: int) -> int:
        """How many messages arrived at or after ``t_ns`` (cheap: counts back from the newest)."""
        count = 0
        for stamp, _ in reversed(self.messages[topic]):
            if stamp < t_ns:
                break
            count += 1
        return count

    def newest(self, topic: str) -> int:
        """Receive time (monotonic ns) of the newest message; -1 when none."""
        return self.messages[topic][-1][0] if self.messages[topic] else -1

    def decoded(self, topic: str):
        """``[(receive time s (monotonic), message)]``."""
        from rclpy.serialization import deserialize_message
        cls = _message_class(self.topics[topic][0])
        return [(stamp * 1e-9, deserialize_message(data, cls)) for stamp, data in self.messages[topic]]

    def latest(self, topic: str):
        from rclpy.serialization import deserialize_message
        if not self.messages[topic]:
            return None
        return deserialize_message(self.messages[topic][-1][1], _message_class(self.topics[topic][0]))

    def write_bag(self, path: Path) -> Path:
        """The recording as a rosbag2 (MCAP), replayable with ``ros2 bag play``."""
        import shutil
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        path = Path(path)
        if path.exists():
            shutil.rmtree(path)
        typestore = get_typestore(Stores.ROS2_JAZZY)
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            for name, (type_name, _) in self.topics.items():
                if not self.messages[name]:
                    continue
                connection = writer.add_connection(name, type_name, typestore=typestore)
                for stamp, data in self.messages[name]:
                    writer.write(connection, stamp + self._wall_offset, data)
        return path

    def node_graph(self, name: str, namespace: str = "/"):
        """``{kind: {topic or service: type}}`` of the running node ``name`` as discovery sees it
        (the ROS infrastructure's own, rosout and the parameter services, left out)."""
        infrastructure = ("/rosout", "/parameter_events")
        n = self.node
        pubs = n.get_publisher_names_and_types_by_node(name, namespace)
        subs = n.get_subscriber_names_and_types_by_node(name, namespace)
        services = n.get_service_names_and_types_by_node(name, namespace)
        private = f"/{name}/"
        parameter_services = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                              "set_parameters", "set_parameters_atomically", "get_type_description")
        return {"publisher": {t: types[0] for t, types in pubs if t not in infrastructure},
                "subscription": {t: types[0] for t, types in subs if t not in infrastructure},
                "service": {t: types[0] for t, types in services
                            if not (t.startswith(private) and t[len(private):] in parameter_services)}}

    def close(self):
        import rclpy
        if self._previous_sigint is not None:
            signal.signal(signal.SIGINT, self._previous_sigint)
            self._previous_sigint = None
        self.executor.shutdown()
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)
