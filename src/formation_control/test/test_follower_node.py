"""The follower node as a real process: stale / NaN / foreign state -> zero command, limits never exceeded.

The follower runs with use_sim_time false (its default here), so the test
stamps the states with its own wall clock; no /clock is needed. Own
process group and a ROS_DOMAIN_ID derived from the test's pid; the
process is always killed on teardown.
"""
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

DOMAIN_ID = str(60 + os.getpid() % 30)

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from formation_msgs.msg import FormationState  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import LaserScan  # noqa: E402

STALE_TIMEOUT = 1.0  # [s]
RATE = 20.0  # follower control rate [Hz]
MARGIN = 0.6  # reaction margin: one control period + DDS delivery + scheduling on a shared machine [s]
V_MAX, W_MAX = 0.7, math.radians(140.0)
SLOT = np.array([[-math.sqrt(3.0), 1.0], [-math.sqrt(3.0), -1.0]])


def _follower_command() -> list[str]:
    return [sys.executable, '-c', 'from formation_control.follower_node import main; main()',
            '--ros-args', '-p', 'robot_id:=robot1', '-p', f'stale_timeout:={STALE_TIMEOUT}',
            '-p', f'rate:={RATE}', '-p', 'use_sim_time:=false']


@pytest.fixture(scope='module')
def harness():
    os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID  # the probe (rclpy.init below) and the node alike
    proc = subprocess.Popen(_follower_command(), env=dict(os.environ), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rclpy.init()
    node = rclpy.create_node('follower_test_probe')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    h = {'node': node, 'proc': proc, 'cmds': [], 'diag': []}
    h['state_pub'] = node.create_publisher(FormationState, '/formation/state', reliable)
    h['best_effort_state_pub'] = node.create_publisher(FormationState, '/formation/state',
                                                       QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    h['scan_pub'] = node.create_publisher(LaserScan, '/robot1/scan', qos_profile_sensor_data)
    node.create_subscription(Twist, '/robot1/cmd_vel',
                             lambda m: h['cmds'].append((time.monotonic(), m.linear.x, m.angular.z)), reliable)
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


def _state(node, t: float, follower_offset=(0.0, 0.0), nan=False, ids=('robot0', 'robot1', 'robot2'),
           leader_speed=0.3):
    msg = FormationState()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = 'map'
    msg.robot_ids = list(ids)
    state = [leader_speed * t, 0.0, 0.0]  # leader driving +x
    for j, slot in enumerate(SLOT):
        off = follower_offset if j == 0 else (0.0, 0.0)
        state += [slot[0] + off[0], slot[1] + off[1], 0.0]
    if nan:
        state[4] = float('nan')
    msg.state = state
    msg.covariance = list((0.01 * np.eye(9)).ravel())
    msg.filter = 'md_ekf'
    return msg


def _scan(node):
    msg = LaserScan()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.header.frame_id = 'robot1/base_link'
    msg.angle_min, msg.angle_max = -math.pi / 2, math.pi / 2
    msg.angle_increment = math.pi / 180.0
    msg.range_min, msg.range_max = 0.05, 8.0
    msg.ranges = [6.0] * 181  # open space
    return msg


def _drive(h, seconds: float, publish_state=True, state_pub='state_pub', **state_kwargs):
    """Publish scans (and states, by h[state_pub]) at 10 Hz for seconds while spinning the probe."""
    node = h['node']
    t_end = time.monotonic() + seconds
    next_pub = 0.0
    while time.monotonic() < t_end:
        now = time.monotonic()
        if now >= next_pub:
            h['scan_pub'].publish(_scan(node))
            if publish_state:
                h[state_pub].publish(_state(node, now, **state_kwargs))
            next_pub = now + 0.1
        rclpy.spin_once(node, timeout_sec=0.02)


def _wait_until_running(h, timeout=20.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        _drive(h, 0.5)
        if any(abs(v) > 0.05 for _, v, _ in h['cmds'][-5:]):
            return
        assert h['proc'].poll() is None, h['proc'].stderr.read().decode()
    pytest.fail('follower never drove on a fresh state')


def _last_status(h):
    for msg in reversed(h['diag']):
        for st in msg.status:
            if st.name == 'formation_control/follower/robot1':
                return st, {kv.key: kv.value for kv in st.values}
    return None, {}


def test_stale_state_stops_the_follower_within_timeout(harness):
    _wait_until_running(harness)
    harness['cmds'].clear()
    t_stop = time.monotonic()
    _drive(harness, STALE_TIMEOUT + MARGIN + 1.5, publish_state=False)  # scans keep coming, states stop
    cmds = np.array(harness['cmds'])
    late = cmds[cmds[:, 0] > t_stop + STALE_TIMEOUT + MARGIN]
    assert late.shape[0] >= 10
    assert np.all(late[:, 1:] == 0.0)  # zero, not merely small
    _, values = _last_status(harness)
    assert values.get('stop_reason') == 'stale'
    assert int(values['stale_events']) >= 1 and int(values['stopped_stale']) >= 1


def test_nan_state_gives_zero_command_and_is_counted(harness):
    _wait_until_running(harness)
    _drive(harness, 1.0, nan=True)
    harness['cmds'].clear()
    _drive(harness, 1.5, nan=True)
    cmds = np.array(harness['cmds'])
    assert cmds.shape[0] >= 10 and np.all(cmds[:, 1:] == 0.0)
    _, values = _last_status(harness)
    assert int(values['rejected_nonfinite']) >= 5
    assert values.get('stop_reason') == 'rejected'


def test_state_without_this_robot_gives_zero_command(harness):
    _wait_until_running(harness)
    _drive(harness, 1.0, ids=('robot0', 'robot7', 'robot2'))
    harness['cmds'].clear()
    _drive(harness, 1.0, ids=('robot0', 'robot7', 'robot2'))
    cmds = np.array(harness['cmds'])
    assert cmds.shape[0] >= 5 and np.all(cmds[:, 1:] == 0.0)
    _, values = _last_status(harness)
    assert int(values['rejected_missing_robot_id']) >= 5


def test_far_slot_behind_commands_stay_in_limits_and_never_reverse(harness):
    _wait_until_running(harness)
    harness['cmds'].clear()
    # Leader standing, and the state says this follower is 12 m ahead of its slot: a huge pull
    # backwards (the heading error is near pi). Within the limits, never reversing (its rear is
    # unseen), and turning round only slowly (omega_behind 0.3 rad/s) once the previous motion is braked.
    _drive(harness, 4.0, follower_offset=(12.0, 1.0), leader_speed=0.0)
    cmds = np.array(harness['cmds'])
    assert cmds.shape[0] >= 40
    assert np.all(cmds[:, 1] <= V_MAX + 1e-9) and np.all(cmds[:, 1] >= 0.0)
    assert np.all(np.abs(cmds[:, 2]) <= W_MAX + 1e-9)
    late = cmds[cmds[:, 0] > cmds[-1, 0] - 1.5]
    assert np.all(late[:, 1] == 0.0) and np.all(np.abs(late[:, 2]) <= 0.3 + 1e-9) and np.any(late[:, 2] != 0.0)


def test_the_follower_takes_the_state_from_a_best_effort_writer(harness):
    # Its state reader is best effort (ros_common.STREAM_QOS): over a lossy link a reliable reader held
    # every state behind a lost one until its repair (seconds). A reliable reader would not match this
    # best-effort writer at all, and the follower would stay stopped on a stale state.
    _wait_until_running(harness)
    _drive(harness, STALE_TIMEOUT + MARGIN, publish_state=False)
    harness['cmds'].clear()
    _drive(harness, 3.0, state_pub='best_effort_state_pub')
    cmds = np.array(harness['cmds'])
    assert cmds.shape[0] >= 20
    assert np.any(np.abs(cmds[-10:, 1]) > 0.05), cmds[-10:]
