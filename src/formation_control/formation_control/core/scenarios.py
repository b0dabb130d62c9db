"""Reference scenarios of the spring-damper formation (paper section 4.3) with their metrics.

Each runs ``simulate_formation`` for a 3-robot triangle (side 2.0 m, so
2.0 m wide) starting at the origin heading +x along the path y = 0, and
returns metrics computed from the simulated ground truth: minimum
clearance to obstacles and between robots, shape error, and where the
shape is recovered (shape error below RECOVERED_ERROR).
"""
from __future__ import annotations

import numpy as np

from formation_control.core.leader_strategy import LeaderParams
from formation_control.core.simulation import (SimulationResult, disc_points, settling_time,
                                               simulate_formation, wall_points)
from formation_control.core.spring_damper import Formation, SpringDamperParams

SPACING = 2.0          # triangle side [m]
RECOVERED_ERROR = 0.2  # shape error below which the shape counts as recovered [m] (10 % of the side)
PATH = np.array([[0.0, 0.0], [30.0, 0.0]])


def triangle_start(spacing: float = SPACING) -> tuple[Formation, np.ndarray]:
    """Return the triangle formation and its rest poses (3,3) at the origin heading +x."""
    formation = Formation.regular(3, spacing)
    poses = np.zeros((3, 3))
    poses[:, :2] = formation.offsets
    return formation, poses


def corridor_points(x0: float, x1: float, width: float, depth: float = 4.0) -> np.ndarray:
    """Return wall points of a corridor of the given width [m] from x0 to x1 through a wall of both sides."""
    h = width / 2.0
    return np.concatenate([wall_points(x0, h, x0, depth), wall_points(x0, -h, x0, -depth),
                           wall_points(x0, h, x1, h), wall_points(x0, -h, x1, -h),
                           wall_points(x1, h, x1, depth), wall_points(x1, -h, x1, -depth)])


def recovery(result: SimulationResult, x_exit: float) -> dict:
    """Return where the shape recovered after every robot passed x_exit: leader distance [m] and time [s]."""
    passed = np.all(result.poses[:, :, 0] > x_exit + 0.35, axis=1)
    if not np.any(passed):
        return {'recovered': False, 'recovery_distance': float('inf'), 'recovery_time': float('inf')}
    k0 = int(np.argmax(passed))
    ok = np.nonzero(result.shape_error[k0:] < RECOVERED_ERROR)[0]
    if ok.size == 0:
        return {'recovered': False, 'recovery_distance': float('inf'), 'recovery_time': float('inf')}
    k1 = k0 + int(ok[0])
    dist = float(np.hypot(*(result.poses[k1, 0, :2] - result.poses[k0, 0, :2])))
    return {'recovered': True, 'recovery_distance': dist,
            'recovery_time': float(result.t[k1] - result.t[k0])}


def _metrics(result: SimulationResult) -> dict:
    return {'min_clearance': float(np.min(result.clearance)),
            'min_robot_distance': float(np.min(result.robot_distance)),
            'max_shape_error': float(np.max(result.shape_error)),
            'final_shape_error': float(result.shape_error[-1]),
            'reached': bool(result.reached), 'duration': float(result.t[-1]),
            'guard_stops': int(result.guard_stops)}


def run_free_space(displacement: np.ndarray = np.array([[0.6, 0.4], [-0.5, -0.3]]),
                   duration: float = 30.0) -> dict:
    """Perturb the followers of a standing triangle; return settling time (5 %) and overshoot."""
    formation, poses = triangle_start()
    poses[1:, :2] += displacement
    result = simulate_formation(formation, poses, None, duration)
    e0 = float(np.sqrt(np.mean(np.sum(displacement ** 2, axis=1))))
    overshoot = 0.0
    for i, d in enumerate(displacement, start=1):
        along = (result.poses[:, i, :2] - formation.offsets[i]) @ (d / np.linalg.norm(d))
        overshoot = max(overshoot, float(-np.min(along)) / float(np.linalg.norm(d)))
    return {'initial_error': e0, 'settling_time': settling_time(result.t, result.shape_error, e0),
            'overshoot': max(overshoot, 0.0), 'final_error': float(result.shape_error[-1]), 'result': result}


def run_corridor(width: float = 1.6, x0: float = 6.0, x1: float = 14.0, duration: float = 80.0) -> dict:
    """Drive the triangle through a corridor narrower than itself; return metrics."""
    formation, poses = triangle_start()
    walls = corridor_points(x0, x1, width)
    result = simulate_formation(formation, poses, PATH, duration, obstacles=lambda t: walls)
    inside = (result.poses[:, :, 0] > x0 + 1.0) & (result.poses[:, :, 0] < x1 - 1.0)
    max_lateral_inside = float(np.max(np.abs(result.poses[:, :, 1])[inside])) if np.any(inside) else 0.0
    return {**_metrics(result), **recovery(result, x1), 'max_lateral_inside': max_lateral_inside,
            'result': result}


def run_door(width: float = 1.0, x_wall: float = 8.0, thickness: float = 0.1, duration: float = 80.0) -> dict:
    """Drive the triangle through a door of the given width in a wall across the path; return metrics."""
    formation, poses = triangle_start()
    h, x1 = width / 2.0, x_wall + thickness
    walls = np.concatenate([wall_points(x_wall, h, x_wall, 5.0), wall_points(x1, h, x1, 5.0),
                            wall_points(x_wall, h, x1, h), wall_points(x_wall, -h, x_wall, -5.0),
                            wall_points(x1, -h, x1, -5.0), wall_points(x_wall, -h, x1, -h)])
    result = simulate_formation(formation, poses, PATH, duration, obstacles=lambda t: walls)
    # One at a time: at no step are two robots inside the door opening together.
    in_door = (result.poses[:, :, 0] > x_wall - 0.35) & (result.poses[:, :, 0] < x1 + 0.35)
    return {**_metrics(result), **recovery(result, x1),
            'max_robots_in_door': int(np.max(np.sum(in_door, axis=1))), 'result': result}


def run_person(t_cross: float, x_cross: float = 6.0, direction: float = 1.0, speed: float = 0.5,
               radius: float = 0.3, duration: float = 80.0) -> dict:
    """A person (disc) walks across the path at x_cross, on y = 0 at t_cross [s]; return metrics.

    Recovery is measured from the peak of the shape error to the time after
    which it stays below RECOVERED_ERROR (leader distance travelled meanwhile).
    """
    formation, poses = triangle_start()

    def person(t: float) -> np.ndarray:
        return disc_points(np.array([x_cross, direction * speed * (t - t_cross)]), radius)

    result = simulate_formation(formation, poses, PATH, duration, obstacles=person)
    peak = int(np.argmax(result.shape_error))
    above = np.nonzero(result.shape_error > RECOVERED_ERROR)[0]
    settled = int(above[-1]) + 1 if above.size else 0
    recovered = settled < result.t.size
    return {**_metrics(result), 'recovered': bool(recovered),
            'recovery_time': float(result.t[settled] - result.t[peak]) if recovered else float('inf'),
            'recovery_distance': float(np.hypot(*(result.poses[settled, 0, :2] - result.poses[peak, 0, :2])))
            if recovered else float('inf'), 'result': result}


def run_turn_back(leader_x: float = 10.5, duration: float = 90.0) -> dict:
    """The door_opens turn (paper Fig. 4): the door to take lies behind the formation; return metrics.

    Two 3 m corridors share a wall with a 1.4 m door at x 8.0-9.4
    (formation_sim world office_door_opens); the 1.5 m triangle stands in
    the south corridor with its leader at (leader_x, 0) heading east, and
    the path turns back through the door and west along the north
    corridor. The robots never reverse (v_reverse_max 0, as in the nodes).
    """
    formation = Formation.regular(3, 1.5)
    poses = np.zeros((3, 3))
    poses[:, :2] = formation.offsets + [leader_x, 0.0]
    segments = [(-2.0, -1.5, 28.0, -1.5), (28.0, -1.5, 28.0, 4.5), (28.0, 4.5, -2.0, 4.5),
                (-2.0, 4.5, -2.0, -1.5), (-2.0, 1.5, 8.0, 1.5), (9.4, 1.5, 23.0, 1.5)]
    walls = np.concatenate([wall_points(*s) for s in segments])
    path = np.array([[leader_x, 0.0], [9.2, 0.6], [8.7, 1.5], [8.0, 2.8], [2.0, 3.0]])
    result = simulate_formation(formation, poses, path, duration, obstacles=lambda t: walls,
                                params=SpringDamperParams(v_reverse_max=0.0))
    north = np.all(result.poses[:, :, 1] > 1.5 + 0.4, axis=1)  # every disc through the door
    return {**_metrics(result), 'all_through_door_at': float(result.t[np.argmax(north)]) if np.any(north)
            else float('inf'), 'result': result}


def run_corridor_turn_round(teammate_margin: float = 0.0, duration: float = 120.0,
                            leader_params: LeaderParams = LeaderParams()) -> dict:
    """The route behind the formation in a 3 m corridor (door_safe, loop_250m); return metrics.

    The 1.65 m triangle (the missions' spacing) stands with its leader at (5, 0) heading east in a
    corridor |y| < 1.5 closed at x = 15; the path runs west to (-20, 0), so the leader turns on the spot
    and its followers must pass it. teammate_margin widens every guard's teammate discs
    (simulate_formation); the leader sidesteps them with leader_params' pass_force. Metrics as
    _metrics plus the leader's x at 30 s.
    """
    formation = Formation.regular(3, 1.65)
    poses = np.zeros((3, 3))
    poses[:, :2] = formation.offsets + [5.0, 0.0]
    walls = np.concatenate([wall_points(-25.0, 1.5, 15.0, 1.5), wall_points(-25.0, -1.5, 15.0, -1.5),
                            wall_points(15.0, -1.5, 15.0, 1.5)])
    # The missions' corridor parameters (formation_sim config/scenarios/loop_250m.yaml).
    params = SpringDamperParams(v_reverse_max=0.0, influence_radius=0.27, k_repulsion=1.0)
    result = simulate_formation(formation, poses, np.array([[5.0, 0.0], [-20.0, 0.0]]), duration,
                                obstacles=lambda t: walls, params=params, sensor_range=8.0,
                                teammate_margin=teammate_margin, leader_params=leader_params)
    at_30 = min(int(np.searchsorted(result.t, 30.0 - 1e-9)), len(result.t) - 1)
    return {**_metrics(result), 'leader_x_at_30s': float(result.poses[at_30, 0, 0]), 'result': result}


def run_late_state(state_delay: float, carry: bool = True, duration: float = 50.0) -> dict:
    """The missions' 1.65 m triangle down a 3 m corridor, its controllers steering on a late state; metrics.

    The formation state reaches the controllers 0.25-0.75 s after its scan's stamp (0.25 s nominal,
    up to 0.75 s with 30 % of the observations lost and 200 +- 200 ms late; safety.carry_state).
    simulate_formation's state_delay feeds them poses that old, carried to now (carry) or not.
    Metrics as _metrics plus the followers' 95th-percentile |heading| while driving (the path is
    along +x, so this is how much they weave) [rad] and the leader's x at 20 s.
    """
    formation = Formation.regular(3, 1.65)
    poses = np.zeros((3, 3))
    poses[:, :2] = formation.offsets + [2.0, 0.0]
    walls = np.concatenate([wall_points(-2.0, 1.5, 60.0, 1.5), wall_points(-2.0, -1.5, 60.0, -1.5)])
    result = simulate_formation(formation, poses, np.array([[2.0, 0.0], [24.0, 0.0]]), duration,
                                obstacles=lambda t: walls, sensor_range=8.0, leader_params=LeaderParams(lookahead=2.0),
                                state_delay=state_delay, carry=carry)
    driving = result.t < 35.0   # before the goal (x = 24 at 0.5 m/s from x = 2 is 44 s; stopped robots turn)
    at_20 = min(int(np.searchsorted(result.t, 20.0 - 1e-9)), len(result.t) - 1)
    return {**_metrics(result), 'heading_p95': float(np.percentile(np.abs(result.poses[driving, 1:, 2]), 95)),
            'leader_x_at_20s': float(result.poses[at_20, 0, 0]), 'result': result}
