"""Simulator: spawn shapes, door schedule/trigger/service, scans see doors, boxes, people and robots."""
import math

import numpy as np
import pytest

from formation_sim.core.robot import clearance
from formation_sim.core.simulator import Simulator, formation_offsets
from formation_sim.core.world import load_world

from conftest import SHIPPED, WORLDS


def test_formation_offsets_are_regular_polygons():
    for n in range(2, 6):
        off = formation_offsets(n, 1.5)[:, :2]
        np.testing.assert_array_equal(off[0], [0.0, 0.0])
        assert np.all(off[1:, 0] < 0.0)  # followers behind the leader
        d = np.hypot(*(off[:, None] - off[None]).transpose(2, 0, 1))
        assert d[d > 0].min() == pytest.approx(1.5)  # nearest neighbours at the spacing
    np.testing.assert_allclose(formation_offsets(3, 1.5)[1:, :2], [[-1.5 * math.sqrt(3) / 2, 0.75],
                                                                   [-1.5 * math.sqrt(3) / 2, -0.75]])


@pytest.mark.parametrize('name', SHIPPED)
@pytest.mark.parametrize('count', [1, 3, 5])
def test_spawn_is_collision_free(name, count):
    sim = Simulator(load_world(WORLDS / f'{name}.yaml'), count, seed=0)
    segs = sim.world.static_segments(0.0, sim.door_open)
    poses = np.array([r.pose for r in sim.robots])
    np.testing.assert_allclose(poses[0], sim.world.start)
    for i, r in enumerate(sim.robots):
        others = np.delete(poses[:, :2], i, axis=0)
        assert clearance(r.pose[:2], sim.limits.radius, segs, others, np.full(len(others), sim.limits.radius)) > 0


def test_door_trigger_opens_door_behind_leader_in_followers_view():
    sim = Simulator(load_world(WORLDS / 'office_door_opens.yaml'), 3, seed=0)
    door_mid = sim.world.door('door').segment.reshape(2, 2).mean(axis=0)
    # put the formation where the trigger fires: leader just past the door
    for r, off in zip(sim.robots, formation_offsets(3, sim.spacing)):
        r.pose = np.array([10.0 + off[0], off[1], 0.0])
    assert sim.door_open['door'] is False
    events = sim.step(0.05)
    assert events.doors_changed == [('door', True)]
    leader, follower = sim.robots[0], sim.robots[1]
    bearing = lambda r: math.atan2(*(door_mid - r.pose[:2])[::-1]) - r.pose[2]
    assert abs(bearing(leader)) > math.pi / 2          # outside the leader's 180 deg SICK
    assert abs(bearing(follower)) < math.radians(120)   # inside the follower's 240 deg Hokuyo
    # a follower's Hokuyo beam towards the door centre now passes through (wall behind it at y = 4.5)
    rel = door_mid - follower.pose[:2]
    idx = int(round((math.atan2(rel[1], rel[0]) - sim.hokuyo.angle_min) / sim.hokuyo.angle_increment))
    assert sim.scan(1, 'hokuyo')[idx] > np.hypot(*rel) + 0.5


def test_set_door_service_semantics():
    sim = Simulator(load_world(WORLDS / 'office_door.yaml'), 1, seed=0)
    assert sim.set_door('door', False) == (True, "door 'door' is now closed")
    assert sim.door_open['door'] is False
    ok, message = sim.set_door('nope', True)
    assert not ok and 'no door' in message


def test_scan_sees_robot_person_and_box():
    sim = Simulator(load_world(WORLDS / 'loop_250m.yaml'), 2, seed=0)
    # follower 1.5 m behind the leader: the follower's forward beam hits the leader's disc
    ahead = sim.scan(1, 'sick')[180]
    assert ahead == pytest.approx(1.5 - sim.limits.scan_radius, abs=0.05)
    # box (40, 45) 1 x 1 appears at t = 60 s: a robot at (37, 45) facing east sees 2.5 m only after
    sim.robots[0].pose = np.array([37.0, 45.0, 0.0])
    sim.robots[1].pose = np.array([30.0, 45.0, 0.0])
    before = sim.scan(0, 'sick')[180]
    sim.time = 60.0
    after = sim.scan(0, 'sick')[180]
    assert before > 7.0 and after == pytest.approx(2.5, abs=0.05)
    # a person walking p4 crosses y = 0 at x = 35 (loop [35, -9] <-> [35, 0.5], 0.7 m/s)
    world = sim.world
    t = next(t for t in np.arange(0, 60, 0.05) if abs(world.people[3].position(t)[1] - 0.0) < 0.02)
    sim.people_walked[:] = [p.speed * t for p in world.people]
    sim.robots[0].pose = np.array([32.0, 0.0, 0.0])
    sim.robots[1].pose = np.array([20.0, 0.0, 0.0])
    assert sim.scan(0, 'sick')[180] == pytest.approx(3.0 - world.people[3].radius, abs=0.05)


def test_robots_collide_with_each_other():
    sim = Simulator(load_world(WORLDS / 'loop_250m.yaml'), 2, seed=0)
    for k in range(100):  # the follower drives into the leader
        sim.robots[1].command(0.5, 0.0, sim.time)
        sim.robots[0].command(0.0, 0.0, sim.time)
        sim.step(0.05)
    assert sim.collisions == 1 and sim.robots[1].in_collision
    gap = np.hypot(*(sim.robots[0].pose[:2] - sim.robots[1].pose[:2]))
    assert gap >= 2 * sim.limits.radius - 1e-9


def test_deterministic_for_seed():
    runs = []
    for _ in range(2):
        sim = Simulator(load_world(WORLDS / 'office_door.yaml'), 3, seed=4, systematic_laser_error=True)
        for _ in range(20):
            for r in sim.robots:
                r.command(0.4, 0.1, sim.time)
            sim.step(0.05)
        runs.append((np.array([r.odom_pose for r in sim.robots]), sim.scan(1, 'hokuyo')))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_people_walk_their_loops_and_yield_to_a_robot_ahead():
    sim = Simulator(load_world(WORLDS / 'loop_250m.yaml'), 1, seed=0)
    person = sim.world.people[0]  # [28, -2] <-> [42, -2] at 0.6 m/s
    for _ in range(20):
        sim.step(0.05)
    np.testing.assert_allclose(sim.people()[0][0], [28.6, -2.0], atol=1e-9)
    # a robot standing 0.9 m ahead of the person (disc gap 0.9 - 0.25 - 0.4 < 0.5): the person waits
    sim.robots[0].pose = np.array([29.5, -2.0, 0.0])
    before = sim.people()[0][0].copy()
    for _ in range(20):
        sim.robots[0].command(0.0, 0.0, sim.time)
        sim.step(0.05)
    np.testing.assert_allclose(sim.people()[0][0], before)
    assert sim.collisions == 0
    # the robot leaves: the person walks on
    sim.robots[0].pose = np.array([29.5, -6.0, 0.0])
    sim.step(0.05)
    assert sim.people()[0][0][0] == pytest.approx(before[0] + person.speed * 0.05)
