"""A stand-alone setpoint streamer (run as its own process by the tests):
moves the end effector along +y at SPEED from START, 500 Hz, until killed."""
import sys
import time

import rclpy
from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint


def main():
    x, y, z, speed = map(float, sys.argv[1:5])
    rclpy.init()
    node = rclpy.create_node("setpoint_client")
    pub = node.create_publisher(MultiDOFJointTrajectory, "setpoint", 10)
    while pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    print("streaming", flush=True)
    start = time.monotonic()
    while rclpy.ok():
        t = time.monotonic() - start
        msg = MultiDOFJointTrajectory()
        msg.header.frame_id = "world"
        msg.header.stamp = node.get_clock().now().to_msg()
        point = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = x, y + speed * t, z
        tf.rotation.w = 1.0
        tw = Twist()
        tw.linear.y = speed
        point.transforms, point.velocities = [tf], [tw]
        msg.points = [point]
        pub.publish(msg)
        time.sleep(0.002)


if __name__ == "__main__":
    main()
