"""The controller and the arm simulator cores closed in simulated time (no ROS)."""
