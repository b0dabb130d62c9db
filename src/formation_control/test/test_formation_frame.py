"""The formation frame (formation_frame.TrailFrame) and the leader's limited static repulsion."""
import numpy as np
import pytest

from formation_control.core.formation_frame import RESET_JUMP, TrailFrame
from formation_control.core.spring_damper import path_repulsion
from formation_control.core.spring_damper import SpringDamperParams


def test_driving_straight_the_frame_is_the_leader_pose():
    trail = TrailFrame(1.0)
    for x in np.arange(0.0, 3.0, 0.05):
        frame = trail.update(np.array([x, 2.0, 0.3]))  # heading 0.3 while driving along +x: a crab
    assert frame[:2] == pytest.approx([x, 2.0])
    assert frame[2] == pytest.approx(0.0, abs=1e-9)  # the direction of travel, not the nose


def test_turning_in_place_does_not_turn_the_frame():
    trail = TrailFrame(1.0)
    for x in np.arange(0.0, 2.0, 0.05):
        trail.update(np.array([x, 0.0, 0.0]))
    for yaw in np.linspace(0.0, 2.3, 30):  # 130 deg towards a door behind
        frame = trail.update(np.array([1.95, 0.0, yaw]))
    assert frame[2] == pytest.approx(0.0, abs=1e-9)


def test_the_frame_turns_with_the_chord_of_the_track():
    trail = TrailFrame(1.0)
    for x in np.arange(0.0, 2.0, 0.02):
        trail.update(np.array([x, 0.0, 0.0]))
    corner = np.array([1.98, 0.0])
    for s in np.arange(0.02, 0.62, 0.02):  # 0.6 m north after the corner
        frame = trail.update(np.array([corner[0], s, np.pi / 2]))
    # Chord from 1.0 m back along the track: 0.4 m before the corner, to the leader 0.6 m after it.
    expected = np.arctan2(0.6, 0.4)
    assert frame[2] == pytest.approx(expected, abs=0.03)


def test_the_heading_is_kept_at_the_start_and_a_jump_restarts_the_track():
    trail = TrailFrame(1.0)
    assert trail.frame is None
    assert trail.update(np.array([0.0, 0.0, 1.0]))[2] == pytest.approx(1.0)  # nothing driven yet
    assert trail.update(np.array([0.1, 0.0, 1.0]))[2] == pytest.approx(1.0)  # chord below MIN_CHORD
    assert trail.update(np.array([0.3, 0.0, 1.0]))[2] == pytest.approx(0.0)
    frame = trail.update(np.array([0.3 + 2.0 * RESET_JUMP, 0.0, -0.5]))
    assert frame[2] == pytest.approx(-0.5)  # relocalised: the new pose's heading


def test_bad_chord_and_pose_are_refused():
    with pytest.raises(ValueError):
        TrailFrame(0.1)
    with pytest.raises(ValueError):
        TrailFrame(1.0).update(np.array([0.0, np.nan, 0.0]))


def test_static_obstacles_never_push_the_leader_back_beyond_max_back():
    params = SpringDamperParams()
    # A wall face 0.3 m of clearance straight ahead: a strong push back, and the path goes on through it.
    wall = np.stack([np.full(41, 0.7), np.linspace(-1.0, 1.0, 41)], axis=1)
    pose = np.array([0.0, 0.0, 0.0])
    path_dir = np.array([1.0, 0.0])
    free = path_repulsion(wall, pose, path_dir, params, max_back=10.0)
    assert free[0] < -0.5  # unlimited: the full push back
    limited = path_repulsion(wall, pose, path_dir, params, max_back=0.4)
    assert limited[0] == pytest.approx(-0.4)
    assert limited[1] == pytest.approx(free[1])  # centring kept
    # People (moving points) keep their full push: the leader gives way to them.
    people = path_repulsion(wall, pose, path_dir, params, np.ones(41, dtype=bool), max_back=0.0)
    assert people[0] < -0.5


def drive(trail, points, step=0.02):
    """Feed the trail the leader driving the polyline points (k,2), heading along each leg."""
    for a, b in zip(points[:-1], points[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        yaw = np.arctan2(*(b - a)[::-1])
        for s in np.arange(0.0, np.hypot(*(b - a)), step):
            trail.update(np.array([*(a + (b - a) * s / np.hypot(*(b - a))), yaw]))
    return trail.update(np.array([*points[-1], yaw]))


def test_the_column_lies_along_the_track_round_a_corner():
    trail = TrailFrame(1.0, keep=4.0)
    drive(trail, [(0.0, 0.0), (4.0, 0.0), (4.0, 1.0)])
    column = trail.track_column(1.5, 3)
    frame = trail.frame
    world = np.array([[frame[0] + np.cos(frame[2]) * x - np.sin(frame[2]) * y,
                       frame[1] + np.sin(frame[2]) * x + np.cos(frame[2]) * y] for x, y in column])
    # 1.5 m back: 1.0 m down the north leg, 0.5 m along the east leg; 3.0 m back: 2.0 m along it.
    assert world == pytest.approx(np.array([[4.0, 1.0], [3.5, 0.0], [2.0, 0.0]]), abs=0.03)
    points, arc = trail.track(0.5)
    assert arc[0] == 0.0 and np.all(np.diff(arc) == pytest.approx(0.5))
    assert points[0] == pytest.approx([0.0, 0.0])


def test_a_short_track_continues_the_column_straight_behind():
    trail = TrailFrame(1.0, keep=4.0)
    trail.update(np.array([0.0, 0.0, 0.5]))
    assert trail.track_column(1.5, 3) == pytest.approx(np.array([[0.0, 0.0], [-1.5, 0.0], [-3.0, 0.0]]))


def test_sight_is_blocked_only_by_points_near_the_segment():
    from formation_control.core.spring_damper import sight_blocked, sights_blocked
    wall = np.stack([np.full(21, 1.0), np.linspace(-1.0, 1.0, 21)], axis=1)  # x = 1, |y| <= 1
    assert sight_blocked(wall, np.array([2.0, 0.0]), 0.3)
    assert not sight_blocked(wall, np.array([0.5, 0.0]), 0.3)      # the wall is beyond the target
    assert not sight_blocked(wall, np.array([2.0, 5.0]), 0.3)      # passes 0.56 m above the wall's end
    assert list(sights_blocked(wall, np.array([[2.0, 0.0], [0.5, 0.0], [-2.0, 0.0]]), 0.3)) == [True, False, False]
    assert not sight_blocked(np.zeros((0, 2)), np.array([2.0, 0.0]), 0.3)


def test_a_follower_cut_off_from_its_slot_goes_to_the_track_point_in_sight():
    from formation_control.core.spring_damper import track_target
    # The leader went north through a door at x 0.3..1.7 in a wall y = 1 (a wall from -3 to 0.3 and 1.7 to 3).
    wall = np.concatenate([np.stack([np.linspace(-3.0, 0.3, 34), np.ones(34)], axis=1),
                           np.stack([np.linspace(1.7, 3.0, 14), np.ones(14)], axis=1)])
    trail = TrailFrame(1.0, keep=6.0)
    drive(trail, [(1.0, -1.0), (1.0, 3.0)])
    frame, track = trail.frame, trail.track(0.1)
    pose = np.array([-1.0, 0.0, 0.0])                       # south of the wall, west of the door
    rel = wall - pose[:2]                                   # robot frame (yaw 0)
    slot = trail.track_column(1.5, 3)[1]                    # 1.5 m back on the track: (1.0, 1.5), beyond the wall
    target = track_target(pose, frame, slot, track, rel, 0.3)
    c, s = np.cos(frame[2]), np.sin(frame[2])
    world = frame[:2] + np.array([c * target[0] - s * target[1], s * target[0] + c * target[1]])
    assert abs(world[0] - 1.0) < 0.05 and world[1] <= 1.0 + 1e-9  # on the track, not beyond the door, in sight
    # A slot in sight is kept.
    assert track_target(np.array([1.0, 0.5, np.pi / 2]), frame, slot, track, np.zeros((0, 2)), 0.3) == \
        pytest.approx(slot)


def test_a_shifted_frame_keeps_the_track_where_it_was_driven():
    from formation_control.core import se2
    from formation_control.core.formation_frame import shifted_frame
    frame = np.array([2.0, 1.0, np.pi / 2])
    track = (np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.5]]), np.array([0.0, 1.0, 2.1]))
    moved, (points, arc) = shifted_frame(frame, track, np.array([0.0, 0.3]))   # the leader drove 0.3 m north
    np.testing.assert_allclose(moved, [2.0, 1.3, np.pi / 2])
    in_map = lambda f, p: se2.compose(f, np.c_[p, np.zeros(len(p))])[:, :2]
    np.testing.assert_allclose(in_map(moved, points), in_map(frame, track[0]), atol=1e-12)
    np.testing.assert_allclose(points[:, 0], track[0][:, 0] - 0.3, atol=1e-12)   # 0.3 m further back along it
    np.testing.assert_allclose(arc, track[1] + 0.3)
