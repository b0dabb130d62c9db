"""The formation frame (formation_frame.TrailFrame) and the leader's limited static repulsion."""
import numpy as np
import pytest

from formation_control.core.formation_frame import RESET_JUMP, TrailFrame
from formation_control.core.leader_strategy import leader_repulsion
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
    free = leader_repulsion(wall, pose, path_dir, params, max_back=10.0)
    assert free[0] < -0.5  # unlimited: the full push back
    limited = leader_repulsion(wall, pose, path_dir, params, max_back=0.4)
    assert limited[0] == pytest.approx(-0.4)
    assert limited[1] == pytest.approx(free[1])  # centring kept
    # People (moving points) keep their full push: the leader gives way to them.
    people = leader_repulsion(wall, pose, path_dir, params, np.ones(41, dtype=bool), max_back=0.0)
    assert people[0] < -0.5
