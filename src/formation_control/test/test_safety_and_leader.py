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
    assert v == 0.0 and w == 0.3 and state == safety.GuardState.STOP and np.isclose(clearance, 0.05)
    mid = G.robot_radius + 0.5 * (G.d_stop + G.d_slow)
    v, _, state, _ = safety.guard_command(0.5, 0.0, np.array([[mid, 0.1]]), G)
    assert state == safety.GuardState.SLOW and 0.0 < v < 0.5
    # Obstacle beside (corridor wall) or behind: forward motion untouched.
    for pts in (np.array([[0.2, 0.6], [0.5, -0.6]]), np.array([[-0.4, 0.0]])):
        v, _, state, _ = safety.guard_command(0.5, 0.0, pts, G)
        assert v == 0.5 and state == safety.GuardState.CLEAR
    # Reversing looks behind.
    v, _, state, _ = safety.guard_command(-0.2, 0.0, np.array([[-0.4, 0.0]]), G)
    assert v == 0.0 and state == safety.GuardState.STOP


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
