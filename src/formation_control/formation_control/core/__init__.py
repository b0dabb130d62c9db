"""ROS-agnostic core of formation_control: numpy/scipy only, importable without rclpy."""
