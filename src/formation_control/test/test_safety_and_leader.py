"""Safety guard and leader navigation strategy (pure pursuit with stretch slow-down)."""
import numpy as np
import pytest

from formation_control.core import leader_strategy as ls
from formation_control.core import safety
from formation_control.core.spring_damper import SpringDamperParams

G = safety.GuardParams()
L = ls.LeaderParams()


def test_guard_stops_slows_and_ignores_what_is_not_in_the_way():
    stop_at = np.array([[G.robot_radius + 0.05, 0.0]])
    v, w, state, clearance = safety.guard_command(0.5, 0.3, stop_at, G)
    assert v == 0.0 and w == 0.3 and state == safety.GuardState.STOP
    assert abs(clearance - 0.05) <= G.arc_step + 1e-9  # the arc is sampled every arc_step
    mid = G.robot_radius + 0.5 * (G.d_stop + G.d_slow)
    v, _, state, _ = safety.guard_command(0.5, 0.0, np.array([[mid, 0.1]]), G)
    assert state == safety.GuardState.SLOW and 0.0 < v < 0.5
    # Obstacle beside (corridor wall) or behind: forward motion untouched.
    for pts in (np.array([[0.2, 0.6], [0.5, -0.6]]), np.array([[-0.4, 0.0]])):
        v, _, state, _ = safety.guard_command(0.5, 0.0, pts, G)
        assert v == 0.5 and state == safety.GuardState.CLEAR
    # Reversing looks behind (with a rear view); without one (the SICK: 180 deg front) it is refused.
    rear = safety.GuardParams(rear_visible=True)
    v, _, state, _ = safety.guard_command(-0.2, 0.0, np.array([[-0.4, 0.0]]), rear)
    assert v == 0.0 and state == safety.GuardState.STOP
    v, _, state, _ = safety.guard_command(-0.2, 0.0, np.array([[-3.0, 0.0]]), rear)
    assert v == -0.2 and state == safety.GuardState.CLEAR
    v, w, state, _ = safety.guard_command(-0.2, 0.4, np.zeros((0, 2)), G)
    assert v == 0.0 and w == 0.4 and state == safety.GuardState.STOP


def test_guard_slows_and_stops_a_turn_that_swings_into_a_wall():
    # Wall beside, outside the straight band: straight on is clear, a tight left turn reaches it.
    def wall(y):
        return np.stack([np.linspace(-1.0, 1.5, 251), np.full(251, y)], axis=1)
    v, _, state, _ = safety.guard_command(0.2, 0.0, wall(0.5), G)
    assert v == 0.2 and state == safety.GuardState.CLEAR
    assert safety.arc_clearance(wall(0.5), 0.2, 0.0, G) == np.inf
    # Turning radius 0.1 m: the centre's lateral offset reaches 0.1 m after ~0.16 m of arc (slow) ...
    v, w, state, clearance = safety.guard_command(0.2, 2.0, wall(0.5), G)
    assert 0.0 < v < 0.2 and w == 2.0 and state == safety.GuardState.SLOW and G.d_stop < clearance < G.arc_slow
    # ... and 0.06 m after ~0.12 m (stop, the turn goes on).
    v, w, state, _ = safety.guard_command(0.2, 2.0, wall(0.46), G)
    assert v == 0.0 and w == 2.0 and state == safety.GuardState.STOP
    # Turning away from it is free.
    assert safety.guard_command(0.2, -2.0, wall(0.46), G)[2] == safety.GuardState.CLEAR


def test_carry_points_expresses_an_old_scan_in_the_current_pose():
    pts = np.array([[2.0, 0.0], [1.0, 1.0]])
    now = safety.carry_points(pts, np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.0, np.pi / 2]))
    assert np.allclose(now, [[0.0, -1.5], [1.0, -0.5]])
    assert safety.carry_points(pts, None, np.zeros(3)) is pts


def test_guard_speed_is_monotone_in_clearance():
    xs = np.linspace(G.robot_radius, G.robot_radius + 1.0, 50)
    speeds = [safety.guard_command(0.6, 0.0, np.array([[x, 0.0]]), G)[0] for x in xs]
    assert np.all(np.diff(speeds) >= -1e-12) and speeds[0] == 0.0 and speeds[-1] == 0.6


def test_guard_params_validate():
    with pytest.raises(ValueError):
        safety.GuardParams(d_stop=0.6, d_slow=0.5).validate()


def test_scan_to_points_drops_invalid_returns():
    pts = safety.scan_to_points(np.array([1.0, np.nan, np.inf, 0.01, 2.0]), -np.pi / 2, np.pi / 4, 0.05, 8.0)
    assert pts.shape == (2, 2)
    assert np.allclose(pts[0], [0.0, -1.0], atol=1e-12) and np.allclose(pts[1], [0.0, 2.0], atol=1e-12)


def test_pure_pursuit_on_a_straight_line_and_at_the_goal():
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    v, w, reached, _ = ls.pure_pursuit(path, np.array([1.0, 0.0, 0.0]), 0.0, L)
    assert np.isclose(v, L.v_nominal) and abs(w) < 1e-12 and not reached
    v, w, reached, _ = ls.pure_pursuit(path, np.array([1.0, 0.5, 0.0]), 0.0, L)
    assert w < 0.0  # left of the path: turn right, towards it
    v, w, reached, _ = ls.pure_pursuit(path, np.array([9.8, 0.0, 0.0]), 0.0, L)
    assert reached and v == 0.0 and w == 0.0


def test_carrot_walks_the_lookahead_along_the_path():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 5.0]])
    carrot, seg = ls.carrot_point(path, np.array([0.5, 0.0, 0.0]), 1.0)
    assert np.allclose(carrot, [1.0, 0.5]) and seg == 1
    carrot, _ = ls.carrot_point(path, np.array([1.0, 4.9, 0.0]), 1.0)
    assert np.allclose(carrot, [1.0, 5.0])


def test_leader_slows_when_the_formation_is_stretched():
    factors = [ls.stretch_factor(e, L) for e in np.linspace(0.0, 4.0, 41)]
    assert factors[0] == 1.0 and factors[-1] == 0.0
    assert np.all(np.diff(factors) <= 1e-12)
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    v_ok = ls.pure_pursuit(path, np.array([1.0, 0.0, 0.0]), 0.0, L)[0]
    v_lag = ls.pure_pursuit(path, np.array([1.0, 0.0, 0.0]), 1.2, L)[0]
    assert 0.0 < v_lag < v_ok


def test_leader_step_within_limits_and_stops_at_goal():
    sdp = SpringDamperParams()
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    pose, cmd, u = np.zeros(3), np.zeros(2), np.zeros(2)
    from formation_control.core.formation_model import unicycle_increment
    from formation_control.core import se2
    reached = False
    for _ in range(400):
        v, w, reached, _, u = ls.leader_step(path, pose, 0.0, np.zeros((0, 2)), cmd, u, 0.1, L, sdp)
        assert -sdp.v_reverse_max <= v <= sdp.v_max and abs(w) <= sdp.omega_max
        cmd = np.array([v, w])
        pose = se2.compose(pose, unicycle_increment(v, w, 0.1))
        if reached and abs(v) < 1e-9:
            break
    assert reached and np.hypot(pose[0] - 3.0, pose[1]) < L.goal_tolerance + 0.1


def test_leader_params_validate():
    with pytest.raises(ValueError):
        ls.LeaderParams(stretch_start=2.0, stretch_stop=1.0).validate()


def test_no_reverse_turns_round_only_slowly_for_a_pull_from_behind():
    from formation_control.core.spring_damper import force_to_unicycle
    sdp = SpringDamperParams(v_reverse_max=0.0)
    # u behind the robot: no reverse, only a slow turn round (a brief pull from behind is waited out).
    prev = np.zeros(2)
    for _ in range(20):
        v, w, _, u = force_to_unicycle(np.array([-1.0, 0.1]), np.zeros(3), np.array([-0.3, 0.05]), prev, 0.1, sdp)
        prev = np.array([v, w])
    assert v == 0.0 and 0.0 < w <= sdp.omega_behind + 1e-12 and u[0] < 0.0
    # u ahead-left: drives and turns towards it as usual.
    v, w, _, _ = force_to_unicycle(np.array([0.5, 0.5]), np.zeros(3), np.array([0.3, 0.3]), np.zeros(2), 0.1, sdp)
    assert v > 0.0 and w > 0.0
    # With reverse allowed (core simulation, full-circle scans) u behind still backs off.
    v, _, _, _ = force_to_unicycle(np.array([-1.0, 0.0]), np.zeros(3), np.array([-0.3, 0.0]), np.zeros(2), 0.1,
                                   SpringDamperParams())
    assert v < 0.0


def test_teammates_are_guarded_as_full_discs():
    ring = safety.disc_outline(np.array([[1.0, 0.0]]), G.robot_radius)
    assert ring.shape == (24, 2) and np.allclose(np.hypot(*(ring - [1.0, 0.0]).T), G.robot_radius)
    # Teammate centre 1.0 m ahead: disc gap 0.2 m -> the guard slows (the laser would see it 0.28 m wide).
    v, _, state, clearance = safety.guard_command(0.5, 0.0, ring, G)
    assert state == safety.GuardState.SLOW and np.isclose(clearance, 0.2, atol=G.arc_step)


def test_moving_memory_keeps_a_standing_person_flagged_then_forgets():
    from formation_control.core.spring_damper import MovingMemory
    mem = MovingMemory(duration=8.0, radius=0.3)
    person = np.array([[2.0, 0.0], [2.1, 0.1]])
    wall = np.array([[0.0, 3.0]])
    pts = np.concatenate([person, wall])
    assert mem.update(0.0, pts, np.array([True, True, False])).tolist() == [True, True, False]
    # The person stopped (scan differencing sees nothing moving): still flagged, the wall is not.
    assert mem.update(3.0, pts, np.zeros(3, bool)).tolist() == [True, True, False]
    assert mem.update(9.0, pts, np.zeros(3, bool)).tolist() == [False, False, False]
    assert mem.update(9.5, pts, None) is None


def test_teammate_sigma_follows_the_relative_position_covariance():
    """Leader-centric state of 3 robots: known 2-sigma radii of each teammate seen from each robot."""
    from formation_control.core.safety import teammate_sigma
    rel = np.array([[5.0, 5.0, 0.3], [-1.0, 0.0, 0.0], [-1.0, 1.0, 0.0]])
    p = np.eye(9) * 1e-6
    p[3:5, 3:5] = np.diag([0.04, 0.01])      # robot1 relative position: sigma 0.2 m (x)
    p[6:8, 6:8] = np.diag([0.0009, 0.0009])  # robot2: 0.03 m
    p[3:5, 6:8] = p[6:8, 3:5] = np.diag([0.0045, 0.0])  # correlated in x
    s0 = teammate_sigma(p, rel, 0)           # the leader: mates' own blocks
    assert s0 == pytest.approx([2 * 0.2, 2 * 0.03], rel=1e-3)
    s1 = teammate_sigma(p, rel, 1)           # robot1: leader (its own block + heading lever 1 m x 1e-3)
    var_x = 0.04 + 0.0009 - 2 * 0.0045
    assert s1[0] == pytest.approx(2 * (0.2 + 1.0 * 1e-3), rel=1e-3)
    assert s1[1] == pytest.approx(2 * (np.sqrt(max(var_x, 0.01 + 0.0009)) + 1.0 * 1e-3), rel=1e-3)


def test_guard_caps_the_speed_so_the_base_can_stop_in_time():
    """A wall 0.45 m ahead: the linear slow-down alone allows 0.65 x 0.875 = 0.57 m/s, more than a 0.5 m/s^2
    base can stop from in 0.35 m; the braking cap allows 0.54 m/s. A decel-limited robot that follows the
    guarded command from full speed stops short of the wall whenever it first sees it."""
    wall = np.array([[G.robot_radius + 0.45, 0.0]])
    v, _, state, clearance = safety.guard_command(0.65, 0.0, wall, G)
    assert 0.45 - G.arc_step - 1e-9 <= clearance <= 0.45        # the arc's clearance: sampled every arc_step
    cap = safety.braking_speed(clearance - G.d_stop, G.decel, G.latency)
    assert state == safety.GuardState.SLOW and v == pytest.approx(cap) and v < 0.65 * 0.875
    assert v * G.latency + v ** 2 / (2 * G.decel) == pytest.approx(clearance - G.d_stop)
    assert safety.braking_speed(0.0, G.decel, G.latency) == 0.0
    dt = 0.01
    for start in (0.8, 1.0, 1.5, 3.0):                 # clearance at which the robot, at 0.7 m/s, first sees it
        x, speed, command, t_cmd = 0.0, 0.7, 0.7, 0.0
        lag = []                                        # commands reach the base one latency later
        for k in range(int(10.0 / dt)):
            t = k * dt
            if t >= t_cmd:                               # 10 Hz controller asking for full speed, then the guard
                command = safety.guard_command(0.7, 0.0, np.array([[G.robot_radius + start - x, 0.0]]), G)[0]
                t_cmd += 0.1
            lag.append(command)
            applied = lag[-int(G.latency / dt) - 1] if len(lag) > G.latency / dt else 0.7
            speed = float(np.clip(applied, speed - G.decel * dt, speed + G.decel * dt))
            x += speed * dt
        assert start - x > 0.0, (start, start - x)       # never touched (clearance to the disc boundary > 0)
        assert start - x < G.d_slow                       # and it did come close: the guard is not a wall


def test_dead_reckon_carries_the_state_pose_by_the_held_command():
    pose = np.array([1.0, 2.0, np.pi / 2])
    assert np.allclose(safety.dead_reckon(pose, np.array([0.5, 0.0]), 0.2), [1.0, 2.1, np.pi / 2])
    assert np.allclose(safety.dead_reckon(pose, np.array([0.5, 0.3]), 0.0), pose)       # fresh state: unchanged
    assert np.allclose(safety.dead_reckon(pose, np.array([0.5, 0.3]), -1.0), pose)      # stamp from the future
    turn = safety.dead_reckon(np.zeros(3), np.array([0.0, 1.0]), 0.25)
    assert np.allclose(turn, [0.0, 0.0, 0.25])
    # a wall 0.5 m ahead of the 0.25 s old pose is 0.34 m ahead of the robot driving 0.65 m/s
    now = safety.dead_reckon(np.zeros(3), np.array([0.65, 0.0]), 0.25)
    assert np.allclose(safety.carry_points(np.array([[0.5, 0.0]]), np.zeros(3), now), [[0.5 - 0.1625, 0.0]])


def test_without_teammates_drops_returns_within_each_teammates_radius():
    from formation_control.core.safety import without_teammates
    pose = np.array([1.0, 2.0, np.pi / 2])  # facing +y
    mates = np.array([[1.0, 4.0, 0.0], [3.0, 2.0, 0.0]])  # 2 m ahead, 2 m to the right
    points = np.array([[2.0, 0.0], [2.0, 0.5], [2.0, 0.65], [0.0, -2.0], [0.0, -2.55], [5.0, 5.0]])
    kept = without_teammates(points, pose, mates, np.array([0.55, 0.6]))
    np.testing.assert_allclose(kept, [[2.0, 0.65], [5.0, 5.0]])
    np.testing.assert_allclose(without_teammates(points, pose, mates[:0], np.zeros(0)), points)


def test_pose_at_stamp_interpolates_inside_and_integrates_the_commands_past_the_newest_state():
    from collections import deque
    from formation_control.core.safety import pose_at_stamp
    history = deque([(10.0, np.array([0.0, 0.0, 0.0])), (10.25, np.array([0.0, 0.0, 0.25]))])
    turning = [(10.2, 0.0, 1.0), (10.35, 0.0, -1.0)]  # on the spot: +1 rad/s, then -1 rad/s from 10.35 s
    np.testing.assert_allclose(pose_at_stamp(history, 10.125, None, turning), [0.0, 0.0, 0.125])
    # 0.2 s past the newest state: +0.1 rad then -0.1 rad, back at 0.25 (one held command: 0.05 or 0.45)
    np.testing.assert_allclose(pose_at_stamp(history, 10.45, None, turning), [0.0, 0.0, 0.25], atol=1e-12)
    np.testing.assert_allclose(pose_at_stamp(history, 10.3, None, turning), [0.0, 0.0, 0.30], atol=1e-12)
    straight = [(9.0, 0.5, 0.0)]
    moved = pose_at_stamp(history, 10.45, None, straight)
    np.testing.assert_allclose(moved[:2], 0.1 * np.array([np.cos(0.25), np.sin(0.25)]), atol=1e-12)
    fallback = np.array([9.0, 9.0, 0.0])
    np.testing.assert_allclose(pose_at_stamp(history, 11.5, fallback, straight), fallback)  # beyond 1 s ahead
    np.testing.assert_allclose(pose_at_stamp(history, 10.45, None, []), [0.0, 0.0, 0.25])  # no command: standing
    assert pose_at_stamp(deque(), 10.0, None, straight) is None


def test_pass_force_pushes_the_leader_off_a_teammate_beside_its_way():
    """Known answers of leader_strategy.pass_force: heading +x, a teammate 0.5 m ahead and 0.8 m to the
    left, the guard needing 1.0 m: 0.3 m missing with the 0.1 m margin -> 3 N/m x 0.3 m to the right."""
    p = ls.LeaderParams(pass_gain=3.0, pass_margin=0.1, pass_window=2.0)
    east = np.array([1.0, 0.0])
    force = ls.pass_force(np.zeros(2), east, np.array([[0.5, 0.8]]), np.array([1.0]), p, 0.4)
    assert force == pytest.approx([0.0, -0.9])
    mirrored = ls.pass_force(np.zeros(2), east, np.array([[0.5, -0.8]]), np.array([1.0]), p, 0.4)
    assert mirrored == pytest.approx([0.0, 0.9])
    # None for a teammate on the line (it gives way itself), behind, beyond the window, far enough
    # aside, or with the gain off; two mirrored teammates cancel.
    for mate, params in (([1.0, 0.2], p), ([-0.6, 0.8], p), ([2.5, 0.8], p), ([0.5, 1.2], p),
                         ([0.5, 0.8], ls.LeaderParams(pass_gain=0.0))):
        assert np.all(ls.pass_force(np.zeros(2), east, np.array([mate]), np.array([1.0]), params, 0.4) == 0.0)
    both = ls.pass_force(np.zeros(2), east, np.array([[0.5, 0.8], [0.5, -0.8]]), np.array([1.0, 1.0]), p, 0.4)
    assert both == pytest.approx([0.0, 0.0])


def test_the_leader_passes_only_after_standing_for_pass_wait():
    monitor = ls.passing_monitor(ls.LeaderParams(pass_wait=4.0, pass_hold=8.0))
    assert not any(monitor.update(0.1 * k, 0.3) for k in range(50))          # driving
    standing = [monitor.update(5.0 + 0.1 * k, 0.0) for k in range(60)]       # standing from t = 5 s
    assert not any(standing[:40]) and all(standing[40:])                     # passes from t = 9 s
    with pytest.raises(ValueError, match='pass_wait'):
        ls.LeaderParams(pass_wait=0.0).validate()


def test_passing_distance_is_the_band_half_width_plus_the_disc():
    assert safety.passing_distance(G, np.array([0.4, 0.5])) == pytest.approx(
        G.robot_radius + G.side_margin + np.array([0.4, 0.5]))


def test_base_speed_follows_the_commands_at_the_acceleration_limit():
    """Known answers of the sim's ramp (|dv/dt| <= 0.5 m/s^2): braking from 0.6 m/s for 0.4 s leaves 0.4 m/s."""
    assert safety.base_speed([], 1.0, 0.5) == 0.0
    assert safety.base_speed([(0.0, 0.6, 0.0), (0.1, 0.0, 0.0)], 0.5, 0.5) == pytest.approx(0.4)
    assert safety.base_speed([(0.0, 0.0, 0.0), (0.1, 0.6, 0.0)], 0.5, 0.5) == pytest.approx(0.2)
    assert safety.base_speed([(0.0, 0.6, 0.0), (0.1, 0.0, 0.0)], 5.0, 0.5) == 0.0       # at rest, no overshoot
    ramp = [(0.1 * k, 0.7 if k < 10 else 0.3, 0.0) for k in range(15)]                # 0.7 m/s, then 0.3 from 1 s
    assert safety.base_speed(ramp, 1.5, 0.5) == pytest.approx(0.45)


def test_guard_caps_the_speed_on_the_arc_it_drives():
    """A jamb beside the straight band but on the arc of a right turn: the robot must be able to stop on
    that arc (the straight clearance alone set no braking cap: inf)."""
    jamb = np.array([[0.6, -0.48]])
    v, omega = 0.7, -0.5
    arc = safety.arc_clearance(jamb, v, omega, G)
    assert np.isinf(safety.directional_clearance(jamb, 1.0, G)) and G.arc_slow < arc < 0.55
    v_out, _, state, clearance = safety.guard_command(v, omega, jamb, G)
    assert clearance == arc and state == safety.GuardState.SLOW
    assert v_out == pytest.approx(safety.braking_speed(arc - G.d_stop, G.decel, G.latency)) and v_out < 0.6


def test_a_braking_base_does_not_turn_into_the_jamb_it_coasts_past():
    """Commanded to stop and turn right on the spot at 0.45 m/s: the base still covers 0.2 m, and the
    right turn's arc meets the jamb within it; the guard keeps a turn whose arc clears the coast.
    Standing, or without the base's speed, the turn on the spot is untouched."""
    jamb = np.array([[0.3, -0.46]])
    v_base, omega = 0.45, -0.7
    need = v_base * G.latency + v_base ** 2 / (2 * G.decel) + G.d_stop
    assert safety.arc_clearance(jamb, v_base, omega, G) < need
    _, omega_out, _, _ = safety.guard_command(0.0, omega, jamb, G, v_base)
    assert omega_out != omega and safety.arc_clearance(jamb, v_base, omega_out, G) >= need
    assert safety.guard_command(0.0, omega, jamb, G, 0.0)[1] == omega
    assert safety.guard_command(0.0, omega, jamb, G)[1] == omega
    # Nothing on the coast's arc: the turn stays.
    assert safety.guard_command(0.0, omega, np.array([[3.0, 0.0]]), G, v_base)[1] == omega


def test_carry_state_moves_teammates_by_their_velocity_and_puts_me_where_my_commands_took_me():
    from formation_control.core.safety import MAX_CARRY_AGE, carry_state
    poses = np.array([[1.0, 0.0, 0.1], [0.0, 1.0, 0.2], [0.0, -1.0, -0.3]])
    velocities = np.array([[0.5, 0.0], [0.0, -0.2], [0.4, 0.4]])
    own_now = np.array([0.3, 1.1, 0.5])
    out = carry_state(poses, velocities, 1, own_now, 0.5)
    np.testing.assert_allclose(out[0], [1.25, 0.0, 0.1])
    np.testing.assert_allclose(out[1], own_now)
    np.testing.assert_allclose(out[2], [0.2, -0.8, -0.3])
    np.testing.assert_allclose(poses[0], [1.0, 0.0, 0.1])                    # the state itself is not changed
    far = carry_state(poses, velocities, 1, own_now, 10.0)                   # never beyond MAX_CARRY_AGE
    np.testing.assert_allclose(far[0, :2], poses[0, :2] + MAX_CARRY_AGE * velocities[0])
    np.testing.assert_allclose(carry_state(poses, velocities, 1, own_now, -1.0)[[0, 2]], poses[[0, 2]])
