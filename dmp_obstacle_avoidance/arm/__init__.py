"""The arm: its kinematics from the URDF (pinocchio), its links as capsules fitted to the
URDF's collision geometry (coal), the measured arm's link rows for the controller, and the IK
layer with null-space link avoidance that the simulator and a real-robot bridge run. pinocchio
and coal are imported here only (DESIGN.md 5c); no rclpy, no PyBullet."""
