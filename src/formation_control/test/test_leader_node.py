"""The leader node as a real process, closed through a unicycle integrated in the test.

use_sim_time false: the test stamps states with its wall clock. Own process
group, ROS_DOMAIN_ID from the pid, always killed on teardown.
"""
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

DOMAIN_ID = str(30 + os.getpid() % 25)

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from formation_msgs.msg import FormationState, MissionStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, Twist  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

from formation_control.core import se2  # noqa: E402
from formation_control.core.formation_model import unicycle_increment  # noqa: E402

GOAL = (3.0, 0.0)  # [m]
GOAL_TOLERANCE = 0.3  # leader default [m]
SLOT = [(-math.sqrt(3.0), 1.0), (-math.sqrt(3.0), -1.0)]


@pytest.fixture(scope='module')
def harness():
    cmd = [sys.executable, '-c', 'from formation_control.leader_node import main; main()',
           '--ros-args', '-p', 'rate:=20.0', '-p', 'use_sim_time:=false']
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID  # the probe (rclpy.init below) and the node alike
    proc = subprocess.Popen(cmd, env=dict(os.environ), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rclpy.init()
    node = rclpy.create_node('leader_test_probe')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    h = {'node': node, 'cmds': [], 'status': [], 'diag': [], 'proc': proc}
    h['state_pub'] = node.create_publisher(FormationState, '/formation/state', reliable)
    h['path_pub'] = node.create_publisher(Path, '/planning/local_path', reliable)
    h['scan_pub'] = node.create_publisher(LaserScan, '/robot0/scan', qos_profile_sensor_data)
    node.create_subscription(Twist, '/robot0/cmd_vel',
                             lambda m: h['cmds'].append((time.monotonic(), m.linear.x, m.angular.z)), reliable)
    node.create_subscription(MissionStatus, '/mission/leader_status', lambda m: h['status'].append(m), reliable)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: h['diag'].append(m), reliable)
    try:
        yield h
    finally:
        node.destroy_node()
        rclpy.shutdown()
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=5)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def _path(node) -> Path:
    msg = Path()
    msg.header.frame_id = 'map'
    msg.header.stamp = node.get_clock().now().to_msg()
    for x in np.linspace(0.0, GOAL[0], 7):
        p = PoseStamped()
        p.header = msg.header
        p.pose.position.x, p.pose.position.y = float(x), GOAL[1]
        p.pose.orientation.w = 1.0
        msg.poses.append(p)
    return msg


def _state(node, pose) -> FormationState:
    msg = FormationState()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = 'map'
    msg.robot_ids = ['robot0', 'robot1', 'robot2']
    msg.state = [float(v) for v in pose] + [SLOT[0][0], SLOT[0][1], 0.0, SLOT[1][0], SLOT[1][1], 0.0]
    msg.covariance = list((0.01 * np.eye(9)).ravel())
    return msg


def _scan(node) -> LaserScan:
    msg = LaserScan()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.angle_min, msg.angle_increment = -math.pi / 2, math.pi / 180.0
    msg.angle_max = math.pi / 2
    msg.range_min, msg.range_max = 0.05, 8.0
    msg.ranges = [6.0] * 181
    return msg


def test_leader_drives_the_path_and_reports_reached(harness):
    node = harness['node']
    pose = np.array([0.0, 0.2, 0.1])  # a little off the path
    last = time.monotonic()
    t_end = last + 40.0
    next_pub = 0.0
    reached_at = None
    while time.monotonic() < t_end:
        now = time.monotonic()
        # Integrate the latest command as a unicycle: the test is the robot.
        if harness['cmds']:
            _, v, w = harness['cmds'][-1]
            pose = se2.compose(pose, unicycle_increment(v, w, now - last))
        last = now
        if now >= next_pub:
            harness['path_pub'].publish(_path(node))
            harness['state_pub'].publish(_state(node, pose))
            harness['scan_pub'].publish(_scan(node))
            next_pub = now + 0.1
        rclpy.spin_once(node, timeout_sec=0.01)
        if harness['status'] and harness['status'][-1].state == MissionStatus.REACHED and reached_at is None:
            reached_at = now
        if reached_at is not None and now > reached_at + 1.0:
            break
        assert harness['proc'].poll() is None, harness['proc'].stderr.read().decode()
    assert reached_at is not None, 'leader never reported REACHED'
    assert np.hypot(pose[0] - GOAL[0], pose[1] - GOAL[1]) < GOAL_TOLERANCE + 0.15
    cmds = np.array(harness['cmds'])
    assert np.max(cmds[:, 1]) > 0.3  # it really drove
    assert np.all(cmds[:, 1] <= 0.7 + 1e-9) and np.all(np.abs(cmds[:, 2]) <= math.radians(140) + 1e-9)
    final = cmds[cmds[:, 0] > reached_at + 0.5]
    assert final.shape[0] > 0 and np.all(final[:, 1:] == 0.0)  # stopped at the goal
    assert harness['status'][-1].distance_to_goal < GOAL_TOLERANCE + 0.15


def test_leader_stops_on_stale_state(harness):
    node = harness['node']
    pose = np.array([0.0, 0.0, 0.0])
    harness['path_pub'].publish(_path(node))
    # A new goal far from the last one re-arms the leader; then states stop.
    msg = _path(node)
    for p in msg.poses:
        p.pose.position.y = 5.0
    t0 = time.monotonic()
    while time.monotonic() < t0 + 2.0:
        harness['path_pub'].publish(msg)
        harness['state_pub'].publish(_state(node, pose))
        harness['scan_pub'].publish(_scan(node))
        rclpy.spin_once(node, timeout_sec=0.1)
    assert any(abs(w) > 0.1 or abs(v) > 0.05 for t, v, w in harness['cmds'] if t > t0 + 1.0)
    t_stop = time.monotonic()
    harness['cmds'].clear()
    while time.monotonic() < t_stop + 2.5:
        harness['scan_pub'].publish(_scan(node))
        rclpy.spin_once(node, timeout_sec=0.1)
    late = np.array([c for c in harness['cmds'] if c[0] > t_stop + 1.0 + 0.6])
    assert late.shape[0] >= 5 and np.all(late[:, 1:] == 0.0)


def _counter(diag: list, key: str) -> int:
    values = [kv.value for m in diag for st in m.status if st.name.endswith('leader') for kv in st.values
              if kv.key == key]
    return int(values[-1]) if values else -1


def test_a_path_at_1e308_m_is_rejected_and_counted_the_leader_lives_on(harness):
    # The fuzzer's path that killed the leader in CI (stop 17): finite points whose differences overflow.
    node = harness['node']
    pose = np.array([0.0, 0.0, 0.0])
    hostile = _path(node)
    for k, p in enumerate(hostile.poses):
        p.pose.position.x, p.pose.position.y = (1e308, -1e308) if k % 2 else (-1e308, 1e308)
    far = _path(node)
    far.poses[-1].pose.position.x = 2e6  # beyond MAX_COORD (1e6 m), finite differences
    harness['diag'].clear()
    t0 = time.monotonic()
    while time.monotonic() < t0 + 3.0:
        harness['path_pub'].publish(hostile)
        harness['path_pub'].publish(far)
        harness['state_pub'].publish(_state(node, pose))
        harness['scan_pub'].publish(_scan(node))
        rclpy.spin_once(node, timeout_sec=0.1)
        assert harness['proc'].poll() is None, harness['proc'].stderr.read().decode()
    received, rejected = _counter(harness['diag'], 'paths_received'), _counter(harness['diag'], 'paths_rejected')
    assert rejected >= 20 and received - rejected >= 2  # the good paths of the tests before it count too
