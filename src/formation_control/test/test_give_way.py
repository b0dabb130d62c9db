"""core.give_way: the part of the leader's path ahead, and the push of a follower off it."""
import numpy as np
import pytest

from formation_control.core.give_way import give_way_force, path_ahead

STRAIGHT = np.array([[0.0, 0.0], [10.0, 0.0]])


def test_path_ahead_starts_at_the_leader_and_has_the_length():
    ahead = path_ahead(STRAIGHT, np.array([2.0, 0.5]), 3.0)
    np.testing.assert_allclose(ahead, [[2.0, 0.0], [5.0, 0.0]])
    bend = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 5.0]])
    ahead = path_ahead(bend, np.array([1.0, -0.2]), 2.0)
    np.testing.assert_allclose(ahead, [[1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    assert np.sum(np.hypot(*np.diff(ahead, axis=0).T)) == pytest.approx(2.0)
    np.testing.assert_allclose(path_ahead(bend, np.array([3.0, 9.0]), 4.0), [[2.0, 5.0]])  # past the end
    assert path_ahead(np.zeros((0, 2)), np.zeros(2), 3.0).shape == (0, 2)


def test_force_is_a_spring_off_the_path_zero_beyond_the_clearance():
    ahead = path_ahead(STRAIGHT, np.zeros(2), 3.0)
    f = give_way_force(np.array([1.5, 0.4]), ahead, 1.0, 1.5, 5.0)
    np.testing.assert_allclose(f, [0.0, 1.5 * 0.6])
    f = give_way_force(np.array([1.5, -0.9]), ahead, 1.0, 1.5, 5.0)
    np.testing.assert_allclose(f, [0.0, -1.5 * 0.1])
    assert not np.any(give_way_force(np.array([1.5, 1.2]), ahead, 1.0, 1.5, 5.0))
    assert not np.any(give_way_force(np.array([4.5, 0.0]), ahead, 1.0, 1.5, 5.0))  # beyond the 3 m ahead
    np.testing.assert_allclose(give_way_force(np.array([1.0, 0.0]), ahead, 1.0, 1.5, 1.2), [0.0, 1.2])  # on it: left, capped
    assert not np.any(give_way_force(np.array([1.0, 0.0]), ahead, 0.0, 1.5, 1.2))  # clearance 0: off


def test_a_follower_behind_the_leader_is_left_alone_one_ahead_on_a_u_turn_is_pushed():
    u_turn = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.5], [0.0, 1.5]])  # the leader drives out and back
    leader = np.array([1.0, 0.0])
    behind = np.array([-0.8, 0.0])
    assert not np.any(give_way_force(behind, path_ahead(u_turn, leader, 3.0), 1.0, 1.5, 1.5))
    leader = np.array([4.0, 1.0])  # turning: the way back passes the follower at (2.5, 1.2)
    f = give_way_force(np.array([2.5, 1.2]), path_ahead(u_turn, leader, 3.0), 1.0, 1.5, 1.5)
    np.testing.assert_allclose(f, [0.0, -1.5 * 0.7])


def test_overflowing_paths_give_no_force():
    huge = np.array([[0.0, 0.0], [1e308, 1e308], [-1e308, 1e308]])
    assert not np.any(give_way_force(np.array([1.0, 0.0]), path_ahead(huge, np.zeros(2), 3.0), 1.0, 1.5, 1.5))
    assert np.all(np.isfinite(give_way_force(np.array([1.0, 0.0]), huge, 1.0, 1.5, 1.5)))


def test_resample_keeps_the_ends_and_the_spacing():
    from formation_control.core.give_way import resample
    out = resample(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.6]]), 0.25)
    np.testing.assert_allclose(out[[0, -1]], [[0.0, 0.0], [1.0, 0.6]])
    steps = np.hypot(*np.diff(out, axis=0).T)
    assert out.shape == (8, 2) and np.all(steps <= 0.25 + 1e-12) and np.allclose(steps[:-1], 0.25)
    np.testing.assert_allclose(resample(np.array([[2.0, 3.0]]), 0.25), [[2.0, 3.0]])


def test_path_xy_rejects_other_frames_and_points_non_finite_or_beyond_1e6_m():
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from formation_control.ros_common import path_xy

    def path(points, frame='map'):
        msg = Path()
        msg.header.frame_id = frame
        for x, y in points:
            p = PoseStamped()
            p.pose.position.x, p.pose.position.y = x, y
            msg.poses.append(p)
        return msg
    np.testing.assert_array_equal(path_xy(path([(0.0, 1.0), (1e6, -1e6)])), [[0.0, 1.0], [1e6, -1e6]])
    assert path_xy(path([])).shape == (0, 2)
    for bad in ([(0.0, 0.0), (1e308, -1e308)], [(0.0, 0.0), (1.5e6, 0.0)], [(float('nan'), 0.0)],
                [(0.0, float('-inf'))]):
        assert path_xy(path(bad)) is None, bad
    assert path_xy(path([(0.0, 0.0)], frame='odom')) is None


def test_resample_refuses_an_overflowing_polyline():
    from formation_control.core.give_way import resample
    with pytest.raises(ValueError, match='length'):
        resample(np.array([[-1e308, 0.0], [1e308, 0.0]]), 0.25)
