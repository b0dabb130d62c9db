"""ROS-agnostic core of formation_sim: numpy/scipy only, importable without rclpy."""
