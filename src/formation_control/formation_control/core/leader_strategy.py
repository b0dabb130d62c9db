"""Leader navigation strategy (paper Algorithm 1, LeaderNavigationStrategy): pure pursuit on the local path.

Choice: pure pursuit (Coulter 1992) — the carrot is the first path point at
least ``lookahead`` ahead of the projection of the leader on the path;
curvature kappa = 2 y_c / L_c² (carrot in the leader frame), omega = v kappa.
It needs no cost map (the local planner already avoided the risk) and is
smooth. The nominal speed is reduced when the formation is stretched (the
followers lag) and near the goal; at the goal (within ``goal_tolerance``)
the leader stops.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_control.core import se2
from formation_control.core.recovery import RecoveryParams, StuckMonitor
from formation_control.core.spring_damper import (SpringDamperParams, force_to_unicycle, path_repulsion,
                                                  saturate_command)


@dataclass(frozen=True)
class LeaderParams:
    """Pure-pursuit and slow-down parameters (units in brackets)."""

    lookahead: float = 1.2           # carrot distance [m]
    v_nominal: float = 0.5           # cruise speed [m/s]
    goal_tolerance: float = 0.3      # goal reached within this distance [m]
    slowdown_radius: float = 1.5     # speed ramps down within this distance of the goal [m]
    stretch_start: float = 0.3       # shape error where slowing starts [m]
    stretch_stop: float = 1.5        # shape error where the leader waits (speed floor) [m]
    stretch_min_factor: float = 0.2  # speed factor at stretch_stop [1]
    stretch_halt: float = 3.0        # shape error beyond which the leader waits [m]
    turn_in_place: float = 1.2       # carrot bearing beyond which the leader turns in place [rad]
    b_track: float = 2.0             # damper pulling the leader's virtual velocity to the pursuit velocity [N s/m]
    pass_gain: float = 3.0           # sideways push per metre a teammate ahead is too near the path [N/m]; 0 = off
    pass_margin: float = 0.1         # lateral room kept beyond what the guard needs to pass a teammate [m]
    pass_window: float = 2.0         # teammates up to this far ahead along the path count [m]
    pass_wait: float = 4.0           # the leader standing this long passes teammates (core.recovery) [s]
    pass_hold: float = 8.0           # ... for this long [s]

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent parameter."""
        for name in ('lookahead', 'v_nominal', 'goal_tolerance', 'turn_in_place', 'b_track'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)}')
        if not (np.isfinite(self.pass_wait) and self.pass_wait > 0.0):
            raise ValueError(f'pass_wait must be > 0, got {self.pass_wait}')
        for name in ('pass_gain', 'pass_margin', 'pass_window', 'pass_hold'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        if not 0.0 <= self.stretch_start < self.stretch_stop <= self.stretch_halt:
            raise ValueError('need 0 <= stretch_start < stretch_stop <= stretch_halt')
        if not 0.0 <= self.stretch_min_factor <= 1.0:
            raise ValueError('stretch_min_factor must be in [0, 1]')


def carrot_point(path: np.ndarray, pose: np.ndarray, lookahead: float) -> tuple[np.ndarray, int]:
    """Return the carrot (2,) on the polyline path (k,2) and the index of the segment it lies on."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if path.shape[0] == 1:
        return path[0].copy(), 0
    a, b = path[:-1], path[1:]
    ab = b - a
    seg_len2 = np.maximum(np.sum(ab ** 2, axis=1), 1e-12)
    t = np.clip(np.sum((pose[:2] - a) * ab, axis=1) / seg_len2, 0.0, 1.0)
    proj = a + t[:, None] * ab
    k = int(np.argmin(np.sum((proj - pose[:2]) ** 2, axis=1)))
    # Walk along the path from the projection until the lookahead arc length is used up.
    remaining = lookahead
    start = proj[k]
    for idx in range(k, path.shape[0] - 1):
        left = float(np.hypot(*(b[idx] - start)))
        if left >= remaining:
            return start + (b[idx] - start) / max(left, 1e-12) * remaining, idx
        remaining -= left
        start = b[idx]
    return path[-1].copy(), path.shape[0] - 2


def stretch_factor(shape_err: float, params: LeaderParams) -> float:
    """Return the speed factor in [min_factor, 1] for a formation shape error [m]."""
    if shape_err <= params.stretch_start:
        return 1.0
    if shape_err >= params.stretch_halt:
        return 0.0
    frac = (shape_err - params.stretch_start) / (params.stretch_stop - params.stretch_start)
    return float(max(params.stretch_min_factor, 1.0 - frac))


def pure_pursuit(path: np.ndarray, pose: np.ndarray, shape_err: float, params: LeaderParams
                 ) -> tuple[float, float, bool, int]:
    """Return (v, omega, reached, segment) for the leader pose (3,) on the path (k,2) in the map."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    goal = path[-1]
    dist_goal = float(np.hypot(*(goal - pose[:2])))
    if dist_goal <= params.goal_tolerance:
        return 0.0, 0.0, True, path.shape[0] - 1
    carrot, seg = carrot_point(path, pose, params.lookahead)
    local = se2.relative(pose, np.array([carrot[0], carrot[1], 0.0]))
    dist2 = max(local[0] ** 2 + local[1] ** 2, 1e-9)
    bearing = float(np.arctan2(local[1], local[0]))
    v = params.v_nominal * stretch_factor(shape_err, params)
    v *= min(1.0, dist_goal / params.slowdown_radius) if params.slowdown_radius > 0 else 1.0
    v = max(v, 0.0)
    if abs(bearing) > params.turn_in_place:
        return 0.0, float(np.sign(bearing)) * 0.8, False, seg
    omega = v * 2.0 * local[1] / dist2
    if v < 1e-3:
        # Standing still (waiting for followers): still face the carrot.
        omega = 0.5 * bearing
    return float(v), float(omega), False, seg


def pass_force(position: np.ndarray, path_dir: np.ndarray, mates: np.ndarray, need: np.ndarray,
               params: LeaderParams, beside: float) -> np.ndarray:
    """Return the sideways force (2,) [N, map] that takes the leader past teammates ahead (beyond the paper).

    Turning round in a corridor (door_safe, loop_250m) the leader has to drive past its followers.
    Its guard stops it while a teammate's disc (radius + 2 sigma, safety.teammate_sigma) reaches into
    its swept band, i.e. while the teammate's lateral distance from the leader's line of travel is
    below ``need`` (m,) [m]: band half-width + disc radius. A follower squeezed against the wall
    cannot make that room; the leader, on the corridor's centre line, can. So every teammate
    (mates (m,2), map) between ``beside`` [m] behind and ``pass_window`` ahead along ``path_dir``
    (unit, map) pushes the leader sideways, away from it, pass_gain x the lateral room missing
    (need + pass_margin - |lateral|). Only teammates beside the line, |lateral| >= ``beside`` [m]:
    one standing on it (a follower in the door the leader turns back to, door_opens) has to give
    way itself (core.give_way), and pushing the leader off would only turn it from its door.
    Teammates on both sides cancel: the followers must move. Without it, the core simulation
    (scenarios.run_corridor_turn_round with the nodes' 2 sigma) and the missions stood for good,
    0.9 m from a follower. Callers apply it only once the leader has stood for pass_wait
    (passing_monitor): acting at once, it also pushed the leader off its turn into the door_opens
    door past a follower there, and the leader drove loops in the south corridor (goal at 106 and
    115 s instead of 86.5 s, formation_sim).
    """
    mates = np.asarray(mates, dtype=float).reshape(-1, 2)
    if mates.shape[0] == 0 or params.pass_gain <= 0.0:
        return np.zeros(2)
    normal = np.array([-path_dir[1], path_dir[0]])  # left of the direction of travel
    rel = mates - np.asarray(position, dtype=float)[:2]
    along, lateral = rel @ path_dir, rel @ normal
    missing = np.asarray(need, dtype=float).reshape(-1) + params.pass_margin - np.abs(lateral)
    acting = ((along > -beside) & (along < params.pass_window) & (np.abs(lateral) >= beside) & (missing > 0.0)
              & np.isfinite(missing))
    if not np.any(acting):
        return np.zeros(2)
    away = -np.sign(lateral[acting])
    return params.pass_gain * float(np.sum(away * missing[acting])) * normal


def passing_monitor(params: LeaderParams) -> StuckMonitor:
    """Return the monitor (core.recovery, fed the leader's guarded commands) that says when pass_force acts."""
    return StuckMonitor(RecoveryParams(wait=params.pass_wait, hold=params.pass_hold))


def leader_step(path: np.ndarray, pose: np.ndarray, shape_err: float, scan_points: np.ndarray,
                previous: np.ndarray, virtual_velocity: np.ndarray, dt: float, params: LeaderParams,
                sd_params: SpringDamperParams, moving: np.ndarray | None = None,
                mates: np.ndarray | None = None, mate_need: np.ndarray | None = None
                ) -> tuple[float, float, bool, bool, np.ndarray]:
    """Return (v, omega, reached, clamped, u): the leader's command (paper Algorithm 1, LeaderNavigationStrategy).

    Pure pursuit gives the speed (stretch and goal slow-down) and the carrot;
    the leader's virtual mass tracks u* = v·unit(carrot - p) through a damper
    (b_track) and is pushed by the obstacle repulsion of its own scan
    (k,2, robot frame), so it yields to people like the followers do; the
    same force -> (v, omega) conversion and limits as the followers. mates (m,2, map) and
    mate_need (m,) [m]: the teammates and the lateral distance at which the guard lets the leader
    pass each (pass_force). At the goal it stops (zero command, rate-limited). The guard is applied
    by the caller.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    v_pp, omega_pp, reached, _ = pure_pursuit(path, pose, shape_err, params)
    if reached:
        v, omega, clamped = saturate_command(0.0, 0.0, previous, dt, sd_params)
        return v, omega, True, clamped, np.zeros(2)
    carrot, _ = carrot_point(path, pose, params.lookahead)
    to_carrot = carrot - pose[:2]
    dist = float(np.hypot(to_carrot[0], to_carrot[1]))
    path_dir = to_carrot / dist if dist > 1e-9 else np.array([np.cos(pose[2]), np.sin(pose[2])])
    # Turning in place towards the carrot: no translation wanted.
    u_target = np.zeros(2) if (v_pp == 0.0 and omega_pp != 0.0) else v_pp * path_dir
    u = np.asarray(virtual_velocity, dtype=float)
    # Static obstacles only centre the leader on its path (a door's jambs), never slow, stop or reverse it:
    # the local path keeps off them and the guard stops in front of them. Allowing them 80 % of the
    # pursuit's pull (max_back) left the leader, slowed by a stretched formation, creeping at 0.02 m/s in
    # front of the door, its virtual velocity pointing anywhere (door_opens, formation_sim).
    rep_world = path_repulsion(scan_points, pose, path_dir, sd_params, moving)
    force = params.b_track * (u_target - u) + rep_world
    if mates is not None and mate_need is not None:
        force = force + pass_force(pose[:2], path_dir, mates, mate_need, params, sd_params.robot_radius)
    carrot_heading = float(np.arctan2(to_carrot[1], to_carrot[0]))
    v, omega, clamped, u = force_to_unicycle(force, pose, u, previous, dt, sd_params, rest_heading=carrot_heading)
    return v, omega, False, clamped, u
