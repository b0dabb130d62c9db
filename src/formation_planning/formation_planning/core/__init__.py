"""ROS-agnostic core of formation_planning: numpy/scipy only, importable without rclpy."""
