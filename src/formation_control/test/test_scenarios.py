"""Closed-loop scenarios (paper 4.3): settling, corridor, door, person. Ground truth from the simulation."""
import numpy as np
import pytest

from formation_control.core import scenarios as sc
from formation_control.core.leader_strategy import LeaderParams

ROBOT_RADIUS = 0.4  # [m], the sim's collision disc too


def test_perturbed_formation_returns_to_its_shape():
    """Gains of SpringDamperParams: measured settling 6.0 s (5 %), overshoot 0.8 %."""
    m = sc.run_free_space()
    assert m['settling_time'] < 8.0
    assert m['overshoot'] < 0.10
    assert m['final_error'] < 0.02


def test_triangle_deforms_into_a_line_through_a_narrow_corridor():
    """2.0 m-wide triangle, 1.6 m corridor, 8 m long: no contact, a line inside, recovery after."""
    m = sc.run_corridor()
    assert m['min_clearance'] > 0.1           # footprint never within 0.1 m of a wall (no contact)
    assert m['min_robot_distance'] > 2 * ROBOT_RADIUS
    assert m['max_lateral_inside'] < 0.2  # a line: every robot within 0.2 m of the corridor axis
    assert m['recovered'] and m['recovery_distance'] < 6.0  # measured 3.7 m of leader travel
    assert m['reached'] and m['guard_stops'] == 0  # not by stalling


def test_formation_passes_a_door_one_robot_at_a_time():
    m = sc.run_door(width=1.0)
    assert m['min_clearance'] > 0.03  # measured 0.056 m: a 0.8 m robot in a 1.0 m door
    assert m['min_robot_distance'] > 2 * ROBOT_RADIUS
    assert m['max_robots_in_door'] == 1
    assert m['recovered'] and m['recovery_distance'] < 6.0  # measured 3.4 m
    assert m['reached']


@pytest.mark.parametrize('t_cross,direction', [(12.0, 1.0), (15.0, -1.0), (18.0, 1.0)])
def test_person_crossing_deforms_the_formation_which_recovers(t_cross, direction):
    # 100 s: with the person on the leader at t = 12 s the leader backs away from them, its track (the
    # formation frame) turns round and the followers go round it twice; the goal is reached at 87 s
    # (70 s with the leader-heading frame). The other crossings: 65-66 s.
    m = sc.run_person(t_cross, direction=direction, duration=100.0)
    assert m['min_clearance'] > 0.1   # nobody touched the person
    assert m['min_robot_distance'] > 2 * ROBOT_RADIUS  # nor each other
    assert m['max_shape_error'] > 0.5  # the formation gave way
    assert m['final_shape_error'] < 0.1
    assert m['reached']


@pytest.mark.parametrize('n', [2, 3, 4, 5])
def test_every_shape_settles_after_a_random_perturbation(n):
    from formation_control.core.simulation import settling_time, simulate_formation
    from formation_control.core.spring_damper import Formation
    f = Formation.regular(n, 2.0)
    poses = np.zeros((n, 3))
    poses[:, :2] = f.offsets
    d = np.random.default_rng(n).uniform(-0.5, 0.5, (n - 1, 2))
    poses[1:, :2] += d
    r = simulate_formation(f, poses, None, 20.0)
    e0 = float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))
    assert settling_time(r.t, r.shape_error, e0) < 8.0  # measured 5.1-6.9 s
    assert r.robot_distance.min() > 2 * ROBOT_RADIUS


def test_formation_turns_a_corner_and_keeps_its_shape():
    from formation_control.core.simulation import simulate_formation
    f, poses = sc.triangle_start()
    r = simulate_formation(f, poses, np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 10.0]]), 60.0)
    assert r.reached
    assert r.shape_error.max() < 1.5  # measured 0.89 m at the corner (outer follower lags)
    assert r.shape_error[-1] < 0.05
    assert np.allclose(r.poses[-1, :, 2], np.pi / 2, atol=0.1)  # everyone faces the new direction


@pytest.mark.parametrize('leader_x', [9.8, 10.5, 11.5])
def test_formation_turns_back_through_a_door_behind_it(leader_x):
    """door_opens geometry: measured min robot distance 1.02-1.27 m, wall clearance 0.09-0.14 m, all robots
    through the door at 37-54 s, goal reached."""
    m = sc.run_turn_back(leader_x)
    assert m['min_clearance'] > 0.05
    assert m['min_robot_distance'] > 2 * ROBOT_RADIUS + 0.1
    assert m['all_through_door_at'] < 60.0
    assert m['reached']


@pytest.mark.parametrize('margin', [0.0, 0.1])
def test_the_formation_turns_round_in_a_3m_corridor(margin):
    """Route behind the formation (door_safe, loop_250m): the followers stand beside the turned leader's
    way, one of them against the wall; the leader sidesteps them (leader_strategy.pass_force) with bare
    teammate discs in the guards and with discs widened by 0.1 m, as the nodes' 2 sigma widens them.
    Measured: goal within 120 s both times, leader at x = -2.4 / 2.1 at 30 s, robots >= 0.97 m apart."""
    m = sc.run_corridor_turn_round(teammate_margin=margin)
    assert m['reached'] and m['leader_x_at_30s'] < 4.0
    assert m['min_robot_distance'] > 2 * ROBOT_RADIUS and m['min_clearance'] > 0.0


def test_without_the_pass_force_the_turn_round_deadlocks():
    """The counter-case that shows what pass_force does: with it off and the discs widened by 0.1 m the
    leader stands at x = 3.9 for good, a follower 0.93 m beside it (as the missions did, README)."""
    m = sc.run_corridor_turn_round(teammate_margin=0.1, duration=40.0,
                                   leader_params=LeaderParams(pass_gain=0.0))
    assert not m['reached'] and m['leader_x_at_30s'] > 3.5 and m['guard_stops'] > 100



def test_a_late_state_carried_to_now_keeps_the_triangle_in_its_lanes():
    """The controllers steer on a state 0.5 s old (30 % loss, 200 +- 200 ms late): carried to now, the triangle
    keeps its shape and pace in a 3 m corridor; steering on the old poses (the ablation) it weaves and stretches."""
    carried = sc.run_late_state(0.5, carry=True)
    stale = sc.run_late_state(0.5, carry=False)
    assert carried['reached'] and carried['min_clearance'] > 0.1 and carried['min_robot_distance'] > 1.0
    assert carried['max_shape_error'] < 1.0, carried['max_shape_error']          # measured 0.65 m
    assert carried['heading_p95'] < 0.7, carried['heading_p95']                  # 0.52 rad (fresh state: 0.28)
    assert carried['leader_x_at_20s'] > 11.0, carried['leader_x_at_20s']         # 11.6 m (fresh: 11.7)
    assert stale['max_shape_error'] > 1.5 and stale['heading_p95'] > 1.2, stale  # 2.03 m, 1.76 rad
    assert not stale['reached']


def test_a_fresh_state_is_not_changed_by_carrying():
    """state_delay 0 is the plain simulation: carry or not, the same trajectory."""
    a, b = sc.run_late_state(0.0, carry=True, duration=15.0), sc.run_late_state(0.0, carry=False, duration=15.0)
    np.testing.assert_array_equal(a['result'].poses, b['result'].poses)
