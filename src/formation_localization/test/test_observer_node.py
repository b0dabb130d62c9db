"""Observer node as a real process: synthetic scans in, FeatureObservations out, bad scans survived."""
from __future__ import annotations

import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Callable, Iterator

import numpy as np
import pytest
import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from formation_msgs.msg import FeatureObservations
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from formation_localization.conversions import observations_from_msg
from formation_localization.core.features import LINE, POINT

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
CONFIG = PACKAGE / 'config' / 'observer.yaml'
BEAMS = 361
RANGE_MAX = 8.0  # [m]
SIGMA = 0.005  # [m]
WAIT = 30.0  # longest wait for discovery + a reply [s]
# Room corner at (3, 2): walls x = 3 and y = 2 seen by a SICK at the robot origin.
WALLS = np.array([[3.0, -3.0, 3.0, 2.0], [3.0, 2.0, -2.0, 2.0]])
TRUE_LINES = np.array([[3.0, 0.0], [2.0, math.pi / 2]])


def _domain_id() -> int:
    """Return a ROS_DOMAIN_ID unlikely to collide with other tests running now (140..229: not the
    planning tests' 113, which may run at the same time, README Tests)."""
    return 140 + (os.getpid() * 17) % 90


def _scan(stamp_sec: int, rng: np.random.Generator) -> LaserScan:
    """Return a SICK LMS-200 scan of the room corner, exact ray cast plus noise."""
    inc = math.pi / (BEAMS - 1)
    phi = -math.pi / 2 + inc * np.arange(BEAMS)
    d = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    a, e = WALLS[:, :2], WALLS[:, 2:] - WALLS[:, :2]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
        w = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
    r = np.where((t > 0) & (w >= 0) & (w <= 1), t, np.inf).min(axis=1)
    r = np.where(r < RANGE_MAX, r + SIGMA * rng.standard_normal(BEAMS), RANGE_MAX)
    msg = LaserScan()
    msg.header.stamp.sec = stamp_sec
    msg.header.stamp.nanosec = 250_000_000
    msg.header.frame_id = 'robot1/base_link'
    msg.angle_min, msg.angle_max, msg.angle_increment = -math.pi / 2, math.pi / 2, inc
    msg.range_min, msg.range_max = 0.02, RANGE_MAX
    msg.scan_time = 0.25
    msg.ranges = r.astype(np.float32).tolist()
    return msg


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT the process group, then SIGKILL it."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=5)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            continue


class Probe:
    """Test-side node: publishes scans on /robot1/scan, collects observations and diagnostics."""

    def __init__(self, domain_id: int) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('observer_probe', context=self.context)
        self.observations: list[FeatureObservations] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.scan_pub = self.node.create_publisher(LaserScan, '/robot1/scan', qos_profile_sensor_data)
        # Best effort on purpose: must match the observer's reliable publisher too.
        self.node.create_subscription(FeatureObservations, '/robot1/observations', self.observations.append,
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def publish_until(self, scan: LaserScan, done: Callable[[], bool], timeout: float = WAIT) -> bool:
        """Publish ``scan`` every 0.2 s while spinning, until ``done()`` or timeout [s]."""
        deadline = time.monotonic() + timeout
        next_pub = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_pub:
                self.scan_pub.publish(scan)
                next_pub = time.monotonic() + 0.2
            self.executor.spin_once(timeout_sec=0.05)
            if done():
                return True
        return done()

    def close(self) -> None:
        """Destroy the probe node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope='module')
def running(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[subprocess.Popen, Probe]]:
    """Start the observer for robot1 as its own process group; always stopped at teardown."""
    domain = _domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    log_path = tmp_path_factory.mktemp('observer') / 'observer.log'
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'formation_localization.observer_node', '--ros-args',
             '-r', '__ns:=/robot1', '-p', 'robot_id:=robot1', '--params-file', str(CONFIG)],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    probe = None
    try:
        probe = Probe(domain)
        yield proc, probe
    finally:
        if probe is not None:
            probe.close()
        _stop(proc)
        print(log_path.read_text(errors='replace'))


def _with_stamp(probe: Probe, sec: int) -> list[FeatureObservations]:
    return [m for m in probe.observations if m.header.stamp.sec == sec]


def test_observations_of_a_synthetic_scan(running):
    proc, probe = running
    scan = _scan(100, np.random.default_rng(0))
    assert probe.publish_until(scan, lambda: bool(_with_stamp(probe, 100))), 'no observations received'
    msg = _with_stamp(probe, 100)[0]
    assert msg.header.stamp.nanosec == 250_000_000
    assert msg.header.frame_id == 'robot1/base_link'
    assert msg.robot_id == 'robot1' and msg.sensor == 'scan'
    features = observations_from_msg(msg)  # validates: finite, symmetric, positive definite
    lines = features.subset(features.types == LINE)
    assert len(lines) == 2
    for truth in TRUE_LINES:
        err = lines.params - truth
        err[:, 1] = (err[:, 1] + math.pi) % (2 * math.pi) - math.pi
        best = np.argmin(np.abs(err).sum(axis=1))
        assert abs(err[best, 0]) < 0.01 and abs(err[best, 1]) < 0.01
    assert np.all(np.linalg.eigvalsh(features.covariances) > 0)
    corners = features.subset(features.types == POINT)
    assert len(corners) == 1 and np.linalg.norm(corners.params[0] - [3.0, 2.0]) < 0.03


def test_malformed_scans_are_rejected_and_counted(running):
    proc, probe = running
    rng = np.random.default_rng(1)
    bad_length = _scan(200, rng)
    bad_length.ranges = bad_length.ranges[:-20]
    bad_increment = _scan(201, rng)
    bad_increment.angle_increment = float('nan')
    bad_range_max = _scan(202, rng)
    bad_range_max.range_max = -1.0
    for _ in range(3):
        for bad in (bad_length, bad_increment, bad_range_max):
            probe.scan_pub.publish(bad)
            probe.executor.spin_once(timeout_sec=0.05)

    def rejected() -> int:
        for diag in reversed(probe.diagnostics):
            for status in diag.status:
                if status.name.startswith('/robot1/observer'):
                    return int({kv.key: kv.value for kv in status.values}['scans_rejected'])
        return 0

    good = _scan(300, rng)
    assert probe.publish_until(good, lambda: bool(_with_stamp(probe, 300)) and rejected() >= 1)
    assert proc.poll() is None, 'observer died on a malformed scan'
    assert not [m for m in probe.observations if 200 <= m.header.stamp.sec < 300]
    assert len(observations_from_msg(_with_stamp(probe, 300)[0])) == 3
