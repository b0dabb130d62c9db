"""Robot: command limits, acceleration, timeout, odometry statistics, collisions."""
import math

import numpy as np
import pytest
from scipy import stats

from formation_sim.core.robot import (OdometryNoise, RobotLimits, SimRobot, clamp_command, integrate_odometry,
                                      odometry_increment_covariance, sample_odometry_increment, unicycle_step)

LIMITS = RobotLimits()
NOISE = OdometryNoise()
FREE = (np.zeros((0, 4)), np.zeros((0, 2)), np.zeros(0))


def make_robot(seed=0, pose=(0.0, 0.0, 0.0), noise=NOISE):
    return SimRobot('robot0', np.array(pose), LIMITS, noise, np.random.default_rng(seed))


def test_clamp_and_reject():
    assert clamp_command(0.3, 0.2, LIMITS) == (0.3, 0.2, False)
    v, w, clamped = clamp_command(5.0, -10.0, LIMITS)
    assert (v, w, clamped) == (0.7, -math.radians(140.0), True)
    assert clamp_command(float('nan'), 0.0, LIMITS) is None
    assert clamp_command(0.0, float('inf'), LIMITS) is None


def test_bad_commands_never_reach_state():
    robot = make_robot()
    assert robot.command(float('nan'), 0.0, 0.0) == 'rejected'
    assert robot.command(0.1, float('-inf'), 0.0) == 'rejected'
    assert robot.command(3.0, 0.0, 0.0) == 'clamped'
    for k in range(200):
        robot.command(3.0, 9.0, 0.05 * k)
        robot.step(0.05 * k, 0.05, FREE)
        assert np.all(np.isfinite(robot.pose))
        assert abs(robot.v) <= LIMITS.max_linear + 1e-12 and abs(robot.w) <= LIMITS.max_angular + 1e-12
    assert robot.cmd_rejected == 2 and robot.cmd_clamped == 201
    assert robot.v == pytest.approx(0.7) and robot.w == pytest.approx(math.radians(140.0))


def test_acceleration_limit():
    robot = make_robot()
    robot.command(0.7, 0.0, 0.0)
    robot.step(0.0, 0.1, FREE)
    assert robot.v == pytest.approx(LIMITS.max_linear_accel * 0.1)
    for k in range(1, 20):
        robot.command(0.7, 0.0, 0.1 * k)
        robot.step(0.1 * k, 0.1, FREE)
    assert robot.v == pytest.approx(0.7)  # 0.7 / 0.5 = 1.4 s to full speed


def test_command_timeout_stops_robot():
    robot = make_robot()
    robot.command(0.5, 0.0, 0.0)
    t = 0.0
    while t < 0.5:
        robot.step(t, 0.05, FREE)
        t += 0.05
    assert robot.target_v == 0.5
    robot.step(0.55, 0.05, FREE)  # 0.55 s after the last command: stale
    assert robot.target_v == 0.0
    for k in range(40):
        robot.step(0.6 + 0.05 * k, 0.05, FREE)
    assert robot.v == 0.0


def test_unicycle_arc_known_answer():
    # quarter circle of radius 1: v = pi/2, w = pi/2 for 1 s
    np.testing.assert_allclose(unicycle_step(np.zeros(3), math.pi / 2, math.pi / 2, 1.0), [1.0, 1.0, math.pi / 2],
                               atol=1e-12)


def test_odometry_increment_statistics():
    """Sample mean/variance of measured increments match the model (99 % intervals)."""
    rng = np.random.default_rng(5)
    n = 20000
    d_m, dth_m = sample_odometry_increment(np.full(n, 1.0), np.full(n, 0.5), NOISE, (0.0, 0.0), rng)
    cov = odometry_increment_covariance(1.0, 0.5, NOISE)
    for sample, mean, var in ((d_m, 1.0, cov[0, 0]), (dth_m, 0.5, cov[1, 1])):
        z = (sample.mean() - mean) / math.sqrt(var / n)
        assert abs(z) < 2.576
        lo, hi = stats.chi2.ppf([0.005, 0.995], n - 1) * var / (n - 1)
        assert lo < sample.var(ddof=1) < hi


def test_integrated_odometry_covariance_is_consistent():
    """Monte Carlo over 2000 runs of a 20 m path with turns: NEES mean within 99 % bounds for 3 dof."""
    rng = np.random.default_rng(8)
    n_runs, steps = 2000, 100
    d = np.full(steps, 0.2)
    dth = np.where(np.arange(steps) % 25 < 5, 0.15, 0.0)
    d_m, dth_m = sample_odometry_increment(np.broadcast_to(d, (n_runs, steps)),
                                           np.broadcast_to(dth, (n_runs, steps)), NOISE, (0.0, 0.0), rng)
    truth, cov = np.zeros(3), np.zeros((3, 3))
    for k in range(steps):
        truth, cov = integrate_odometry(truth, cov, d[k], dth[k], odometry_increment_covariance(d[k], dth[k], NOISE))
    est = np.zeros((n_runs, 3))
    for k in range(steps):
        th_m = est[:, 2] + 0.5 * dth_m[:, k]
        est[:, 0] += d_m[:, k] * np.cos(th_m)
        est[:, 1] += d_m[:, k] * np.sin(th_m)
        est[:, 2] += dth_m[:, k]
    err = est - truth
    nees = np.einsum('ij,jk,ik->i', err, np.linalg.inv(cov), err)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 3 * n_runs) / n_runs
    assert lo < nees.mean() < hi


def test_sim_robot_odometry_reports_growing_covariance():
    robot = make_robot(seed=2)
    for k in range(100):
        robot.command(0.5, 0.1, 0.05 * k)
        robot.step(0.05 * k, 0.05, FREE)
    assert robot.odom_cov[0, 0] > 0 and robot.odom_cov[2, 2] > 0
    assert np.all(np.linalg.eigvalsh(robot.odom_cov) > 0)
    assert np.linalg.norm(robot.odom_pose[:2] - robot.pose[:2]) < 0.5  # started at the same pose (0, 0, 0)


def test_collision_with_wall_stops_and_counts_once():
    wall = (np.array([[2.0, -5.0, 2.0, 5.0]]), np.zeros((0, 2)), np.zeros(0))
    robot = make_robot()
    t = 0.0
    for _ in range(200):
        robot.command(0.5, 0.0, t)
        robot.step(t, 0.05, wall)
        t += 0.05
    assert robot.collisions == 1 and robot.in_collision
    assert robot.pose[0] <= 2.0 - LIMITS.radius + 1e-9
    assert robot.pose[0] > 2.0 - LIMITS.radius - 0.05
    # backing away ends the episode; driving in again is a second collision
    for _ in range(20):
        robot.command(-0.3, 0.0, t)
        robot.step(t, 0.05, wall)
        t += 0.05
    assert not robot.in_collision
    for _ in range(60):
        robot.command(0.5, 0.0, t)
        robot.step(t, 0.05, wall)
        t += 0.05
    assert robot.collisions == 2


def test_person_walking_into_robot_counts_and_robot_can_escape():
    robot = make_robot()
    person = (np.zeros((0, 4)), np.array([[0.5, 0.0]]), np.array([0.25]))
    assert robot.step(0.0, 0.05, person) is True
    assert robot.collisions == 1
    robot.command(-0.5, 0.0, 0.05)
    x0 = robot.pose[0]
    for k in range(5):
        robot.step(0.05 * (k + 1), 0.05, person)
    assert robot.pose[0] < x0  # moving away is allowed
