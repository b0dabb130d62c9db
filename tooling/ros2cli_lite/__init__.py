"""ros2cli_lite: a small ros2cli-compatible `ros2` command for PyPI ROS 2 Jazzy installs.

Used only when the real ros2cli is not importable (see tooling/bin/ros2).
"""
__version__ = '0.1.0'
