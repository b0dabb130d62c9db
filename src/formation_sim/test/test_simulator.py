"""Simulator: spawn shapes, door schedule/trigger/service, scans see doors, boxes, people and robots."""
import math

import numpy as np
import pytest

from formation_sim.core.robot import clearance
from formation_sim.core.simulator import PERSON_PATIENCE, Simulator, formation_offsets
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


def _waiting_robot_scenario(patience: float | None, duration: float = 60.0) -> dict:
    """Issue 6 deadlock geometry (control_person_crossing): a robot at the mouth of the side corridor the
    person walks out of, heading along the main corridor, that stands while the person's disc is within
    0.6 m of its own in its front half (as the follower's guard and repulsion held robot2) and drives on
    at 0.5 m/s otherwise; it arrives there with the person (stands until the person first is that near).
    The person stops with the robot within PERSON_YIELD_GAP ahead of them."""
    sim = Simulator(load_world(WORLDS / 'control_person_crossing.yaml'), 1, seed=0)
    if patience is not None:
        sim.walkers.patience[:] = patience
    robot = sim.robots[0]
    robot.pose = np.array([13.4, -1.2, 0.0])
    person = sim.world.people[0]  # (14, -11) <-> (14, 11) at 0.4 m/s
    held = 0.0
    min_gap, track, arrived = np.inf, [], False
    for _ in range(int(round(duration / 0.05))):
        centre = sim.people()[0][0]
        rel = centre - robot.pose[:2]
        ahead = rel @ np.array([math.cos(robot.pose[2]), math.sin(robot.pose[2])])
        gap = np.hypot(*rel) - person.radius - sim.limits.radius
        robot_waits = ahead > 0.0 and gap < 0.6
        arrived = arrived or robot_waits
        robot_waits = robot_waits or not arrived
        robot.command(0.0 if robot_waits else 0.5, 0.0, sim.time)
        before = sim.people_walked[0]
        sim.step(0.05)
        held += 0.05 * (arrived and robot_waits and sim.people_walked[0] == before)
        min_gap = min(min_gap, gap)
        track.append(sim.people()[0][0].copy())
    return {'held_both': held, 'min_gap': min_gap, 'track': np.array(track), 'robot': robot.pose.copy(),
            'collisions': sim.collisions}


def test_person_gives_way_to_a_waiting_robot_no_deadlock():
    # Without patience (the old model) the two wait for each other for ever: the person never reaches
    # the main corridor's far side and the robot never passes x = 14.
    stuck = _waiting_robot_scenario(patience=np.inf)
    assert stuck['track'][:, 1].max() < -2.0 and stuck['robot'][0] < 13.5
    assert stuck['held_both'] > 30.0
    # With the shipped model the person waits its patience (2-4 s), steps back along its path, the robot
    # drives on, and the person crosses after it; nobody touches anybody.
    run = _waiting_robot_scenario(patience=None)
    assert run['held_both'] <= PERSON_PATIENCE[1] + 0.05
    assert run['robot'][0] > 25.0
    assert run['track'][:, 1].max() > 2.0  # the person crossed the main corridor
    assert run['min_gap'] > 0.0 and run['collisions'] == 0
    np.testing.assert_allclose(run['track'][:, 0], 14.0)  # always on its own path (walls: none there)
    # Deterministic: same seed, same walk.
    np.testing.assert_array_equal(_waiting_robot_scenario(patience=None)['track'], run['track'])


def test_person_patience_is_seeded_and_bounded():
    world = load_world(WORLDS / 'loop_250m.yaml')
    a, b = Simulator(world, 1, seed=3).walkers.patience, Simulator(world, 1, seed=3).walkers.patience
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, Simulator(world, 1, seed=4).walkers.patience)
    assert np.all((a >= PERSON_PATIENCE[0]) & (a <= PERSON_PATIENCE[1]))


def test_person_boxed_in_stands_and_never_walks_into_a_robot():
    sim = Simulator(load_world(WORLDS / 'loop_250m.yaml'), 2, seed=0)
    for _ in range(20):
        sim.step(0.05)
    centre = sim.people()[0][0].copy()  # [28.6, -2] walking +x
    sim.robots[0].pose = np.array([centre[0] + 1.0, -2.0, 0.0])
    sim.robots[1].pose = np.array([centre[0] - 1.0, -2.0, 0.0])
    for _ in range(400):  # 20 s: several patience cycles
        for r in sim.robots:
            r.command(0.0, 0.0, sim.time)
        sim.step(0.05)
        assert abs(sim.people()[0][0][0] - centre[0]) < 1e-9
    assert sim.collisions == 0
