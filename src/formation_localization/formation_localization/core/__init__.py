"""ROS-agnostic core of formation_localization: numpy/scipy only, importable without rclpy."""
